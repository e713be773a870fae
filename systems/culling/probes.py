"""Seeded camera positions of four kinds, for measuring culling: street level, first floor, rooftop, orbit.

- ``street``: the eye 1.7 m over an open cell at least 1 m from any wall,
  looking at a random azimuth, pitched -10..+8 degrees;
- ``first_floor``: the same cells, the eye 4.5 m up, pitched -25..+5;
- ``rooftop``: the eye 1.7 m over a roof cell (a building of 5 m or more,
  at least 1 m inside its edge), pitched -35..0;
- ``orbit``: the demo's orbit (0.45 of the city's size out, 0.25 up, each
  scaled by 0.8..1.2) at a random angle, looking near the centre.

Open means at most 0.4 m high (steps and platforms are open ground).
"""

from __future__ import annotations

import math

import numpy as np

from engine.city.heightmap import Heightmap, clearance
from engine.errors import InvalidValueError
from engine.render.view import Camera

KINDS = ("street", "first_floor", "rooftop", "orbit")
EYE_HEIGHT = 1.7
FIRST_FLOOR = 4.5
OPEN = 0.4
WALL_GAP = 1.0


def _look(eye: np.ndarray, azimuth: float, pitch: float, width: int, height: int) -> Camera:
    d = np.array([math.cos(pitch) * math.cos(azimuth), math.sin(pitch), math.cos(pitch) * math.sin(azimuth)])
    return Camera(eye=eye, target=eye + 10.0 * d, width=width, height=height)


def probe_cameras(kind: str, count: int, heightmap: Heightmap, bounds: np.ndarray, seed: int = 0,
                  width: int = 320, height: int = 240) -> list[Camera]:
    """``count`` cameras of ``kind`` (see the module docstring) over a city of ``bounds`` with ``heightmap``."""
    if kind not in KINDS:
        raise InvalidValueError(f"probe kind must be one of {KINDS}, got {kind!r}")
    rng = np.random.default_rng(seed)
    hm = heightmap
    heights = np.where(np.isfinite(hm.heights), hm.heights, 0.0)
    xs, zs = hm.centres()
    if kind == "orbit":
        x0, z0, x1, z1 = (float(b) for b in bounds)
        size, centre = max(x1 - x0, z1 - z0), np.array([(x0 + x1) / 2, 0.0, (z0 + z1) / 2])
        out = []
        for _ in range(count):
            a = rng.uniform(0, 2 * math.pi)
            r, up = 0.45 * size * rng.uniform(0.8, 1.2), 0.25 * size * rng.uniform(0.8, 1.2)
            eye = centre + [r * math.sin(a), up, r * math.cos(a)]
            target = centre + [rng.uniform(-0.1, 0.1) * size, 0.0, rng.uniform(-0.1, 0.1) * size]
            out.append(Camera(eye=eye, target=target, width=width, height=height))
        return out
    if kind == "rooftop":
        roof = heights >= 5.0
        inner = clearance(Heightmap(np.where(roof, 0.0, 1.0).astype(np.float32), hm.x0, hm.z0, hm.cell), 0.5)
        cells = np.argwhere(roof & (inner >= WALL_GAP))
        lift, pitch = EYE_HEIGHT, (-35.0, 0.0)
    else:
        cells = np.argwhere(clearance(hm, OPEN) >= WALL_GAP)
        lift, pitch = (EYE_HEIGHT, (-10.0, 8.0)) if kind == "street" else (FIRST_FLOOR, (-25.0, 5.0))
    if len(cells) == 0:
        raise InvalidValueError(f"this city has no cell for a {kind} camera")
    out = []
    for i, j in cells[rng.integers(0, len(cells), count)]:
        eye = np.array([xs[j], heights[i, j] + lift, zs[i]])
        out.append(_look(eye, rng.uniform(0, 2 * math.pi), math.radians(rng.uniform(*pitch)), width, height))
    return out
