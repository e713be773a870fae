"""Numba kernel of the shadow coverage: the shadow height map around each agent, as a sloping shadow line."""

from __future__ import annotations

import numba as nb
import numpy as np

from engine.city.heightmap import level_bilinear
from engine.errors import InvalidValueError


@nb.njit(cache=True, inline="always")
def _line(tops, heights, x0, z0, cell, x, y, z, tolerance, body):
    """Shadow top over (x, z) for an agent whose feet are at y, relative to the feet, clamped to -1..body+1."""
    top = level_bilinear(tops, heights, x0, z0, cell, x, y, z, tolerance, -np.inf)
    return min(max(top - y, -1.0), body + 1.0)


@nb.njit(cache=True, parallel=True)
def shadow_coverage(position, shadow, tolerance, body, span, out):
    """out[a] = (covered fraction, line height over the feet, slope x, slope z) of agent a, (n, 4) float32.

    The shadow top is read like the ambient map (engine.city.heightmap.level_bilinear:
    bilinear among the cells of the quadrant the agent stands in, weighted by
    its position in the cell, only cells at its height; the thesis'
    smoothing across cells), at the agent's axis and ``span`` m to either side
    along x and z: the slopes come from those, so the line tilts where a
    shadow edge crosses the body. Covered fraction = line / ``body`` clamped
    to 0..1. Off the map or NaN: nothing casts (fraction 0, line -1).
    position : (n, 3) float32; shadow : the shadow tops on the ground's
    heights, a :class:`engine.city.heightmap.LevelMap`.
    """
    tops, heights, x0, z0, cell = shadow.values, shadow.heights, shadow.x0, shadow.z0, shadow.cell
    if tops.shape[0] != heights.shape[0] or tops.shape[1] != heights.shape[1]:  # one grid indexes both
        raise InvalidValueError("shadow_coverage: the shadow tops and the heights are not of one shape")
    for a in nb.prange(position.shape[0]):
        x, y, z = np.float64(position[a, 0]), np.float64(position[a, 1]), np.float64(position[a, 2])
        centre = _line(tops, heights, x0, z0, cell, x, y, z, tolerance, body)
        east = _line(tops, heights, x0, z0, cell, x + span, y, z, tolerance, body)
        west = _line(tops, heights, x0, z0, cell, x - span, y, z, tolerance, body)
        south = _line(tops, heights, x0, z0, cell, x, y, z + span, tolerance, body)
        north = _line(tops, heights, x0, z0, cell, x, y, z - span, tolerance, body)
        out[a, 0] = min(max(centre / body, 0.0), 1.0)
        out[a, 1] = centre
        out[a, 2] = (east - west) / (2.0 * span)
        out[a, 3] = (south - north) / (2.0 * span)
