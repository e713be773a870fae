"""Plain numpy reference of the facing kernel, for tests: ``np.arctan2`` and ``np.mod``, no shortcuts."""

from __future__ import annotations

import numpy as np


def face(heading, bearing, velocity, speed, slow, drift, max_turn) -> np.ndarray:
    """What :func:`systems.facing.kernels.face` writes, as a new (n,) float32 array."""
    h = heading.astype(np.float64)
    v = velocity.astype(np.float64)
    with np.errstate(invalid="ignore", over="ignore"):
        v2 = v[:, 0] ** 2 + v[:, 1] ** 2
        walking = (v2 > np.maximum(slow * speed.astype(np.float64), drift) ** 2) & np.isfinite(v2)
        target = np.where(walking, np.arctan2(v[:, 0], v[:, 1]), bearing.astype(np.float64))
    target = np.where(np.isfinite(target), target, h)
    h = np.where(np.isfinite(h), h, target)
    h, target = np.where(np.isfinite(h), h, 0.0), np.where(np.isfinite(target), target, 0.0)
    delta = np.mod(target - h + np.pi, 2 * np.pi) - np.pi
    out = np.mod(h + np.clip(delta, -max_turn, max_turn), 2 * np.pi).astype(np.float32)
    return np.where(out < np.float32(2 * np.pi), out, np.float32(0.0))
