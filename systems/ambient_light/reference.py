"""Plain numpy reference of the ambient lookup (the kernel's rule, written out per agent)."""

from __future__ import annotations

import math

import numpy as np


def lookup_reference(position: np.ndarray, values: np.ndarray, heights: np.ndarray, x0: float, z0: float,
                     cell: float, tolerance: float, open_sky: float) -> np.ndarray:
    nz, nx = values.shape
    out = np.empty(len(position), np.float64)
    for a, (x, y, z) in enumerate(np.asarray(position, np.float64)):
        fx, fz = (x - x0) / cell, (z - z0) / cell
        if not (0 <= fx < nx and 0 <= fz < nz):
            out[a] = open_sky
            continue
        j0, i0 = math.floor(fx - 0.5), math.floor(fz - 0.5)
        tx, tz = fx - 0.5 - j0, fz - 0.5 - i0
        corners = [(i0 + di, j0 + dj, (tz if di else 1 - tz) * (tx if dj else 1 - tx))
                   for di in (0, 1) for dj in (0, 1)]
        kept = [(i, j, w) for i, j, w in corners
                if 0 <= i < nz and 0 <= j < nx and abs(float(heights[i, j]) - y) <= tolerance]
        weight = sum(w for _, _, w in kept)
        if weight > 1e-9:
            out[a] = sum(w * float(values[i, j]) for i, j, w in kept) / weight
        else:
            out[a] = values[min(int(fz), nz - 1), min(int(fx), nx - 1)]
    return out
