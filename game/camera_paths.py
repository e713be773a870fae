"""Camera paths for headless runs: an orbit, and the thesis' descending oval."""

from __future__ import annotations

import math

import numpy as np

from engine.render.view import Camera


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


def place(camera: Camera, path: str, t: float, size: float) -> None:
    """Move ``camera`` to point ``t`` of the named path."""
    camera.eye, camera.target = PATHS[path](t, size)
