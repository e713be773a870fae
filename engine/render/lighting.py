"""Light of a scene (a resource): the one lighting model every draw and every accuracy render uses.

``colour = albedo * (ambient + sun_colour * max(N.L, 0))``. The GLSL is
``engine/render/shaders/lighting.glsl``; :meth:`Sunlight.shade` is its
numpy reference, used by the accuracy tools, so an accuracy figure and the
demo light things the same way.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from engine.errors import InvalidValueError


@dataclass
class Sunlight:
    """A directional light and ambient light; ``direction`` points towards the sun."""

    direction: np.ndarray = field(default_factory=lambda: np.array([0.45, 0.8, 0.35]))
    colour: np.ndarray = field(default_factory=lambda: np.array([0.75, 0.72, 0.66]))
    ambient: np.ndarray = field(default_factory=lambda: np.array([0.35, 0.37, 0.42]))

    def __post_init__(self) -> None:
        d = np.asarray(self.direction, np.float64).reshape(3)
        n = np.linalg.norm(d)
        if not (np.isfinite(d).all() and n > 0):
            raise InvalidValueError(f"sun direction {self.direction} must be finite and non-zero")
        self.direction = d / n
        self.colour = np.asarray(self.colour, np.float64).reshape(3)
        self.ambient = np.asarray(self.ambient, np.float64).reshape(3)

    def apply(self, program) -> None:
        """Set the uniforms of ``lighting.glsl`` in ``program``."""
        program["sun_direction"].value = tuple(float(c) for c in self.direction)
        program["sun_colour"].value = tuple(float(c) for c in self.colour)
        program["ambient_colour"].value = tuple(float(c) for c in self.ambient)

    def shade(self, albedo: np.ndarray, normal: np.ndarray) -> np.ndarray:
        """Reference of the GLSL ``shade``: albedo (..., 3), normals (..., 3) (normalised here) -> (..., 3)."""
        n = np.asarray(normal, np.float64)
        n = n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
        diffuse = np.maximum(n @ self.direction, 0.0)[..., None]
        return np.asarray(albedo, np.float64) * (self.ambient + self.colour * diffuse)
