"""Numba kernel of the ambient lookup: the sky-view factor at each agent, bilinear among cells at its height."""

from __future__ import annotations

import numba as nb
import numpy as np

from engine.city.heightmap import level_bilinear
from engine.errors import InvalidValueError


@nb.njit(cache=True, parallel=True)
def lookup_ambient(position, ambient, tolerance, open_sky, out):
    """out[a] = the ambient map at agent a's feet (n,) float32, written.

    Bilinear between the four cell centres around the point, counting only
    the cells whose surface is within ``tolerance`` m of the agent's height
    (engine.city.heightmap.level_bilinear); agents off the map get ``open_sky``.
    position : (n, 3) float32; ambient : the map as a
    :class:`engine.city.heightmap.LevelMap`.
    """
    values, heights, x0, z0, cell = ambient.values, ambient.heights, ambient.x0, ambient.z0, ambient.cell
    if values.shape[0] != heights.shape[0] or values.shape[1] != heights.shape[1]:  # one grid indexes both
        raise InvalidValueError("lookup_ambient: the map's values and heights are not of one shape")
    for a in nb.prange(position.shape[0]):
        x, y, z = np.float64(position[a, 0]), np.float64(position[a, 1]), np.float64(position[a, 2])
        out[a] = level_bilinear(values, heights, x0, z0, cell, x, y, z, tolerance, open_sky)
