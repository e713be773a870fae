"""Plain numpy reference of the shadow coverage (the kernel's rule, per agent, through the ambient reference's
bilinear-at-the-agent's-height lookup)."""

from __future__ import annotations

import numpy as np

from systems.ambient_light.reference import lookup_reference


def coverage_reference(position: np.ndarray, tops: np.ndarray, heights: np.ndarray, x0: float, z0: float,
                       cell: float, tolerance: float, body: float, span: float) -> np.ndarray:
    p = np.asarray(position, np.float64).reshape(-1, 3)

    def line(dx: float, dz: float) -> np.ndarray:
        moved = p + [dx, 0.0, dz]
        top = lookup_reference(moved, tops, heights, x0, z0, cell, tolerance, -np.inf)
        return np.clip(top - p[:, 1], -1.0, body + 1.0)

    centre = line(0.0, 0.0)
    out = np.empty((len(p), 4))
    out[:, 0] = np.clip(centre / body, 0.0, 1.0)
    out[:, 1] = centre
    out[:, 2] = (line(span, 0.0) - line(-span, 0.0)) / (2 * span)
    out[:, 3] = (line(0.0, span) - line(0.0, -span)) / (2 * span)
    return out
