"""Plain numpy references of the layout encoders, for tests of the numba kernels."""

from __future__ import annotations

import numpy as np

from engine.impostor.layouts import POLE_EPS, LatLongLayout, OctahedralLayout, clamp_to_hemisphere


def encode_latlong(layout: LatLongLayout, directions: np.ndarray, azimuth_step: int = 1) -> np.ndarray:
    """Sample indices (n,) of directions (n, 3): ring by rounded elevation, azimuth by rounded angle."""
    d = clamp_to_hemisphere(directions)
    horizontal = np.hypot(d[:, 0], d[:, 2])
    ring = np.clip(np.floor(np.arctan2(d[:, 1], horizontal) / layout.ring_step + 0.5), 0, layout.elevations - 1)
    phi = np.mod(np.arctan2(d[:, 0], d[:, 2]), 2 * np.pi)
    coarse = layout.azimuths // azimuth_step
    a = np.mod(np.floor(phi / (2 * np.pi / coarse) + 0.5), coarse) * azimuth_step
    a[horizontal < POLE_EPS] = 0
    return (ring * layout.azimuths + a).astype(np.int32)


def encode_octahedral(layout: OctahedralLayout, directions: np.ndarray) -> np.ndarray:
    """Sample indices (n,) of directions (n, 3) through the L1 diamond rotated into the square."""
    d = clamp_to_hemisphere(directions)
    d[np.hypot(d[:, 0], d[:, 2]) < POLE_EPS] = (0.0, 1.0, 0.0)
    p = d / np.abs(d).sum(axis=1, keepdims=True)
    u, w = p[:, 0] + p[:, 2], p[:, 0] - p[:, 2]
    col = np.clip(np.floor((u + 1) * 0.5 * layout.n), 0, layout.n - 1)
    row = np.clip(np.floor((w + 1) * 0.5 * layout.n), 0, layout.n - 1)
    return (row * layout.n + col).astype(np.int32)
