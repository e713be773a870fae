"""Brute force for tests: is an agent's cylinder visible from the eye past the footprint prisms? (numpy, exact rays)

Each agent is sampled as points on its upright cylinder (rings at several
heights, the axis included); a point is seen when the segment from the eye
to it crosses no prism: along the segment's plan projection, no stretch
inside a footprint polygon lies below that footprint's height (the height
is linear along the segment, so each inside stretch is checked at its
ends). An agent with any seen point is visible. This is the exact answer
for the sampled points, independent of tiles, trees, bins and grids.
"""

from __future__ import annotations

import numpy as np

from engine.city.heightmap import points_in_polygon


def _crossings(p0: np.ndarray, p1: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """Parameters t in (0, 1) where the plan segment p0 -> p1 crosses the ring's edges."""
    a, b = ring, np.roll(ring, -1, axis=0)
    d, e = p1 - p0, b - a
    denom = d[0] * e[:, 1] - d[1] * e[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((a[:, 0] - p0[0]) * e[:, 1] - (a[:, 1] - p0[1]) * e[:, 0]) / denom
        u = ((a[:, 0] - p0[0]) * d[1] - (a[:, 1] - p0[1]) * d[0]) / denom
    ok = (denom != 0) & (t > 0) & (t < 1) & (u >= 0) & (u <= 1)
    return t[ok]


def segment_blocked(eye: np.ndarray, point: np.ndarray, footprints, heights) -> bool:
    """Whether the segment from ``eye`` to ``point`` (3,) passes through any prism (footprint, 0..height)."""
    p0, p1 = eye[[0, 2]], point[[0, 2]]
    for ring, h in zip(footprints, heights):
        lo, hi = ring.min(axis=0), ring.max(axis=0)
        if max(p0[0], p1[0]) < lo[0] or min(p0[0], p1[0]) > hi[0] or max(p0[1], p1[1]) < lo[1] \
                or min(p0[1], p1[1]) > hi[1]:
            continue
        ts = np.concatenate([[0.0], np.sort(_crossings(p0, p1, ring)), [1.0]])
        mids = 0.5 * (ts[:-1] + ts[1:])
        inside = points_in_polygon(p0[0] + mids * (p1[0] - p0[0]), p0[1] + mids * (p1[1] - p0[1]), ring)
        for k in np.flatnonzero(inside):
            y0 = eye[1] + ts[k] * (point[1] - eye[1])
            y1 = eye[1] + ts[k + 1] * (point[1] - eye[1])
            if min(y0, y1) < h:
                return True
    return False


def cylinder_points(feet: np.ndarray, radius: float, top: float, rings: int = 4, around: int = 12) -> np.ndarray:
    """Sample points (k, 3) of the upright cylinder over ``feet`` (3,) up to ``top`` m above them."""
    angles = np.linspace(0.0, 2 * np.pi, around, endpoint=False)
    out = [feet + [0.0, y, 0.0] for y in np.linspace(0.0, top, rings)]
    for y in np.linspace(0.0, top, rings):
        for r in (0.5 * radius, radius):
            out += list(feet + np.stack([r * np.cos(angles), np.full(around, y), r * np.sin(angles)], axis=1))
    return np.array(out)


def visible_agents(eye: np.ndarray, position: np.ndarray, radius: float, top: float, footprints, heights
                   ) -> np.ndarray:
    """(n,) bool: agents with at least one sampled cylinder point the eye sees past the prisms."""
    eye = np.asarray(eye, np.float64)
    return np.array([any(not segment_blocked(eye, p, footprints, heights)
                         for p in cylinder_points(np.asarray(f, np.float64), radius, top)) for f in position])
