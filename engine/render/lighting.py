"""The sun and the sky (a resource): the directional part of the one lighting model every draw uses.

``colour = albedo * (ambient + direct * max(N.L, 0))`` (the full model, with
the ambient map and the point lights, is in
``engine/render/shaders/lighting.glsl``); :meth:`Sunlight.shade` is the
numpy reference of this part, used by the accuracy tools, so an accuracy
figure and the demo light things the same way. The sun may be below the
horizon (night): its direct light fades out linearly while its elevation's
sine goes from +HORIZON_FADE to -HORIZON_FADE (half strength at the
horizon, none below -3 degrees), so surfaces facing a set sun are not lit
from under the ground. Point lights: :mod:`engine.render.lights`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from engine.errors import InvalidValueError

# lighting.glsl's switches, set off by Sunlight.apply and on by the lighting plugin's SceneLight
SWITCHES = ("sky_on", "lamps_on", "per_pixel_lamps", "lamp_specular", "lamps_per_fragment", "city_lit",
            "shadow_heights_on", "shadow_map_on")
# texture units of the optional maps, above the crowd's 0..9; every program points its samplers here even when
# nothing is bound, so no two sampler types ever share a unit
UNITS = {"sky_map": 12, "lamp_table": 13, "lamp_tiles": 14, "lamp_list": 15, "shadow_heights": 16,
         "sun_shadow0": 17, "sun_shadow1": 18, "sun_shadow2": 19}
HORIZON_FADE = 0.05  # sine of the elevation over which the direct sunlight fades in (about 3 degrees)


class ProgramLight(Protocol):
    """What a draw lights its programs with: a Sunlight, or the lighting plugin's SceneLight (or the shadow
    plugin's ShadowLight around either). ``switches`` are the values of the model's SWITCHES it sets: a draw
    builds its program with them fixed (shader_library.ProgramVariants); ``apply`` sets every uniform."""

    def switches(self) -> dict[str, bool]: ...

    def apply(self, program) -> None: ...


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
        for name in ("colour", "ambient"):
            value = getattr(self, name)
            if not (np.isfinite(value).all() and (value >= 0).all()):
                raise InvalidValueError(f"sun {name} {value} must be finite and >= 0")

    @property
    def direct(self) -> np.ndarray:
        """The direct sunlight (3,): ``colour`` faded out at and below the horizon (see the module docstring)."""
        return self.colour * float(np.clip(0.5 + self.direction[1] / (2 * HORIZON_FADE), 0.0, 1.0))

    def switches(self) -> dict[str, bool]:
        """The sun alone: every other part of the model off."""
        return dict.fromkeys(SWITCHES, False)

    def apply(self, program) -> None:
        """Set the sun's uniforms of ``lighting.glsl`` in ``program`` and switch the rest of the model off.

        Programs are shared between worlds in one GL context and keep their
        uniforms, so the sky map and lamp switches a lighting plugin's
        SceneLight set on (after this call) must be set off here.
        """
        values = {"sun_direction": tuple(float(c) for c in self.direction),
                  "sun_colour": tuple(float(c) for c in self.direct),
                  "ambient_colour": tuple(float(c) for c in self.ambient), **self.switches(), **UNITS}
        for name, value in values.items():
            if name in program:  # a program that shades nothing (a shadow caster) has none of them
                program[name].value = value

    def shade(self, albedo: np.ndarray, normal: np.ndarray) -> np.ndarray:
        """Reference of the GLSL ``shade``: albedo (..., 3), normals (..., 3) (normalised here) -> (..., 3)."""
        n = np.asarray(normal, np.float64)
        n = n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
        diffuse = np.maximum(n @ self.direction, 0.0)[..., None]
        return np.asarray(albedo, np.float64) * (self.ambient + self.direct * diffuse)
