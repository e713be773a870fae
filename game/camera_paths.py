"""Camera paths for headless runs: an orbit, and the thesis' descending oval; never inside a building.

Paths are laid around the city's centre and scaled by its size. A
:class:`CameraGuide` then keeps the eye out of the geometry: the eye must be
at least ``CLEARANCE`` m above the highest point of the geometry heightmap
within ``REACH`` m of it (the near plane's corners fit inside that disc).
Where a path point is lower, the eye first slides in plan to the nearest
open spot at its height within ``SLIDE`` m (so the oval's street-level end
stays in the streets), else it is lifted. The target is raised onto the
geometry under it, and the eye is lifted further until nothing stands
between it and the target (sampled along the first 90% of the sight line),
so a frame shows what the path looks at, not a wall. Cells off the map
count as open ground.
"""

from __future__ import annotations

import math

import numpy as np

from engine.city.heightmap import Heightmap, nearest_walkable
from engine.render.view import Camera

CLEARANCE = 2.0  # m above the highest geometry within REACH
REACH = 1.5      # m around the eye that must be clear
SLIDE = 30.0     # m the eye may move sideways to stay at its height


def orbit_path(t: float, size: float) -> tuple[np.ndarray, np.ndarray]:
    """Eye and target at ``t`` in [0, 1): one turn around the city centre, 0.45 size out, 0.25 size up."""
    a = 2 * math.pi * t
    r = 0.45 * size
    return np.array([r * math.sin(a), 0.25 * size, r * math.cos(a)]), np.zeros(3)


def oval_path(t: float, size: float) -> tuple[np.ndarray, np.ndarray]:
    """An oval over the city that descends from high above to street level and looks ahead of itself."""
    a = 2 * math.pi * t
    eye = np.array([0.35 * size * math.sin(a), 2.0 + 0.3 * size * (1 - t) ** 2, 0.2 * size * math.cos(a)])
    ahead = np.array([0.35 * size * math.sin(a + 0.3), 0.0, 0.2 * size * math.cos(a + 0.3)])
    return eye, ahead


PATHS = {"orbit": orbit_path, "oval": oval_path}


class CameraGuide:
    """Keeps path points out of a city's geometry (see the module docstring)."""

    def __init__(self, heightmap: Heightmap) -> None:
        self.heightmap = heightmap
        heights = np.where(np.isfinite(heightmap.heights), heightmap.heights, 0.0).astype(np.float32)
        r = int(math.ceil(REACH / heightmap.cell))
        padded = np.pad(heights, r, constant_values=0.0)
        clear = heights.copy()
        nz, nx = heights.shape
        for di in range(-r, r + 1):
            for dj in range(-r, r + 1):
                if (di * di + dj * dj) * heightmap.cell ** 2 <= (REACH + heightmap.cell) ** 2:
                    np.maximum(clear, padded[r + di: r + di + nz, r + dj: r + dj + nx], out=clear)
        self.clear = Heightmap(clear, heightmap.x0, heightmap.z0, heightmap.cell)

    def clear_height(self, x: float, z: float) -> float:
        """Highest geometry within REACH of (x, z), m (0 off the map)."""
        h = float(self.clear.sample(np.array([x]), np.array([z]))[0])
        return h if math.isfinite(h) else 0.0

    def guard(self, eye: np.ndarray) -> np.ndarray:
        """``eye`` moved out of the geometry: slid in plan, or lifted."""
        eye = np.array(eye, np.float64)
        if eye[1] >= self.clear_height(eye[0], eye[2]) + CLEARANCE:
            return eye
        open_cells = self.clear.heights + CLEARANCE <= eye[1]
        if open_cells.any():
            x, z = nearest_walkable(self.clear, open_cells, np.array([eye[0]]), np.array([eye[2]]))[0]
            if math.hypot(x - eye[0], z - eye[2]) <= SLIDE and eye[1] >= self.clear_height(x, z) + CLEARANCE:
                eye[0], eye[2] = x, z
                return eye
        eye[1] = self.clear_height(eye[0], eye[2]) + CLEARANCE
        return eye

    def in_sight(self, eye: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Target raised onto the geometry under it; eye raised until the sight line to it is clear."""
        target = np.array(target, np.float64)
        ground = self.heightmap.sample(np.array([target[0]]), np.array([target[2]]))[0]
        target[1] = max(target[1], float(ground) if math.isfinite(ground) else 0.0)
        f = np.linspace(0.0, 0.9, 64)[1:]
        x, z = eye[0] + f * (target[0] - eye[0]), eye[2] + f * (target[2] - eye[2])
        h = self.heightmap.sample(x, z)
        h = np.where(np.isfinite(h), h, 0.0) + 0.5
        needed = float(((h - f * target[1]) / (1.0 - f)).max())
        eye = np.array(eye, np.float64)
        eye[1] = max(eye[1], needed)
        return eye, target


def path_point(path: str, t: float, bounds: np.ndarray, guide: CameraGuide | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """Eye and target of the named path at ``t`` over a city of ``bounds`` (x0, z0, x1, z1), outside buildings."""
    x0, z0, x1, z1 = (float(b) for b in bounds)
    centre = np.array([(x0 + x1) / 2, 0.0, (z0 + z1) / 2])
    eye, target = PATHS[path](t, max(x1 - x0, z1 - z0))
    eye, target = eye + centre, target + centre
    if guide is None:
        return eye, target
    return guide.in_sight(guide.guard(eye), target)


def place(camera: Camera, path: str, t: float, bounds: np.ndarray, guide: CameraGuide | None = None) -> None:
    """Move ``camera`` to point ``t`` of the named path (see :func:`path_point`)."""
    camera.eye, camera.target = path_point(path, t, bounds, guide)
