"""The default city, made procedurally and deterministically from a seed.

A square of side ``size`` metres: a grid of blocks separated by streets;
most blocks are cut into buildings of varied heights by narrow alleys, some
buildings have a low entrance step in front; a few blocks are open squares
with a raised platform (climbable), a fountain and low garden walls (not
climbable). Every piece is an extruded rectangle.
"""

from __future__ import annotations

import numpy as np

from engine.city.model import City
from engine.errors import InvalidValueError

STEP_HEIGHT = 0.18  # entrance steps, m: climbable
PLATFORM_HEIGHT = 0.35  # raised squares, m: climbable
WALL_HEIGHT = 1.1  # garden walls, m: not climbable
FOUNTAIN_HEIGHT = 0.8


class _Footprints:
    """Collects footprint rings and heights."""

    def __init__(self) -> None:
        self.rings: list[np.ndarray] = []
        self.heights: list[float] = []

    def rect(self, x0: float, z0: float, x1: float, z1: float, height: float) -> None:
        self.ring(np.array([[x0, z0], [x1, z0], [x1, z1], [x0, z1]], np.float64), height)

    def ring(self, ring: np.ndarray, height: float) -> None:
        self.rings.append(ring)
        self.heights.append(float(height))


def make_city(seed: int = 0, size: float = 240.0, block: float = 36.0, street: float = 8.0,
              square_fraction: float = 0.15) -> City:
    """Procedural city of ``size`` x ``size`` metres centred on the origin."""
    if not (np.isfinite(size) and size >= block + 2 * street and block > 8 and street > 1):
        raise InvalidValueError(f"city size {size} must hold at least one {block} m block with {street} m streets")
    rng = np.random.default_rng(seed)
    pitch = block + street
    blocks = int((size - street) // pitch)
    start = -size / 2 + (size - blocks * pitch + street) / 2
    out = _Footprints()
    for bi in range(blocks):
        for bj in range(blocks):
            x0, z0 = start + bi * pitch, start + bj * pitch
            if rng.random() < square_fraction:
                _square(out, rng, x0, z0, x0 + block, z0 + block)
            else:
                _buildings(out, rng, x0, z0, x0 + block, z0 + block)
    half = size / 2
    return City(out.rings, out.heights, [-half, -half, half, half], name=f"city-{seed}-{int(size)}m")


def _square(out: _Footprints, rng, x0, z0, x1, z1) -> None:
    """An open square: a raised platform, a fountain on it, a garden wall."""
    w = x1 - x0
    inset = w * rng.uniform(0.2, 0.3)
    px0, pz0, px1, pz1 = x0 + inset, z0 + inset, x1 - inset, z1 - inset
    out.rect(px0, pz0, px1, pz1, PLATFORM_HEIGHT)
    cx, cz, r = 0.5 * (px0 + px1), 0.5 * (pz0 + pz1), rng.uniform(1.0, 2.0)
    angles = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    out.ring(np.c_[cx + r * np.cos(angles), cz + r * np.sin(angles)], PLATFORM_HEIGHT + FOUNTAIN_HEIGHT)
    wall_z = z0 + 0.5 * inset
    out.rect(x0 + 2.0, wall_z - 0.2, x0 + 0.6 * w, wall_z + 0.2, WALL_HEIGHT)


def _buildings(out: _Footprints, rng, x0, z0, x1, z1) -> None:
    """Cut a block into 1-3 x 1-2 lots; some cuts are alleys, some buildings touch."""
    for ax0, ax1 in _cuts(rng, x0, x1, int(rng.integers(1, 4))):
        for az0, az1 in _cuts(rng, z0, z1, int(rng.integers(1, 3))):
            height = rng.uniform(6, 14) if rng.random() < 0.7 else rng.uniform(14, 32)
            out.rect(ax0, az0, ax1, az1, height)
            if az0 == z0 and rng.random() < 0.25:  # an entrance step onto the street
                mid = 0.5 * (ax0 + ax1)
                out.rect(mid - 1.2, az0 - 1.2, mid + 1.2, az0, STEP_HEIGHT)


def _cuts(rng, lo: float, hi: float, parts: int) -> list[tuple[float, float]]:
    """Split [lo, hi] into ``parts`` spans separated by alleys (2-3 m) or by nothing."""
    edges = np.sort(rng.uniform(0.3, 0.7, parts - 1)) if parts > 1 else np.zeros(0)
    spans, start = [], lo
    for e in edges:
        cut = lo + e * (hi - lo)
        gap = rng.uniform(2.0, 3.0) if rng.random() < 0.6 else 0.0
        spans.append((start, cut - gap / 2))
        start = cut + gap / 2
    spans.append((start, hi))
    return spans
