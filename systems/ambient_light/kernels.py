"""Numba kernel of the ambient lookup: the sky-view factor at each agent, bilinear among cells at its height."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from engine.city.heightmap import clamped_index


@nb.njit(cache=True, parallel=True)
def lookup_ambient(position, values, heights, x0, z0, cell, tolerance, open_sky, out):
    """out[a] = the ambient map at agent a's feet (n,) float32, written.

    Bilinear between the four cell centres around the point, counting only
    the cells whose surface is within ``tolerance`` m of the agent's height
    (an agent on a roof edge reads the roof, not the street below; the
    weights are renormalised); with none of them at its height, the nearest
    cell. Agents whose cell is off the map get ``open_sky``.
    position : (n, 3) float32; values, heights : (nz, nx) float32.
    """
    nz, nx = values.shape
    for a in nb.prange(position.shape[0]):
        x, y, z = np.float64(position[a, 0]), np.float64(position[a, 1]), np.float64(position[a, 2])
        fx, fz = (x - x0) / cell, (z - z0) / cell
        if not (fx >= 0.0 and fz >= 0.0 and fx < nx and fz < nz):  # off the map, or NaN
            out[a] = open_sky
            continue
        gx, gz = fx - 0.5, fz - 0.5
        j0, i0 = int(math.floor(gx)), int(math.floor(gz))
        tx, tz = gx - j0, gz - i0
        total, weight = 0.0, 0.0
        for di in range(2):
            for dj in range(2):
                i, j = i0 + di, j0 + dj
                if i < 0 or j < 0 or i >= nz or j >= nx or abs(heights[i, j] - y) > tolerance:
                    continue
                w = (tz if di else 1.0 - tz) * (tx if dj else 1.0 - tx)
                total += w * values[i, j]
                weight += w
        if weight > 1e-9:
            out[a] = total / weight
        else:
            out[a] = values[clamped_index(fz, nz), clamped_index(fx, nx)]
