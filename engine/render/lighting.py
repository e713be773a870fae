"""Light of a scene (a resource) and the GLSL that every draw shares, so polygons and impostors match."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from engine.errors import InvalidValueError

LIGHT_GLSL = """
uniform vec3 sun_direction;   // towards the sun, unit
uniform vec3 sun_colour;
uniform vec3 ambient_colour;
vec3 shade(vec3 albedo, vec3 normal) {
    float diffuse = max(dot(normalize(normal), sun_direction), 0.0);
    return albedo * (ambient_colour + sun_colour * diffuse);
}
"""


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

    def apply(self, program) -> None:
        """Set the LIGHT_GLSL uniforms of ``program``."""
        program["sun_direction"].value = tuple(float(c) for c in self.direction)
        program["sun_colour"].value = tuple(float(c) for c in self.colour)
        program["ambient_colour"].value = tuple(float(c) for c in self.ambient)
