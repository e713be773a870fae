"""Settings shared by the navigation systems (a resource)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from engine.errors import InvalidValueError


@dataclass(frozen=True)
class NavigationSettings:
    """Parameters of walking in a city.

    max_step : m, the largest height difference an agent steps up or down.
    turn_step : rad, heading increment tried when a step is refused (the
        thesis' small angle), alternately left and right, up to half a turn.
    look_ahead : steps tested ahead (1: the thesis' plain rule; 2 or more:
        the look-ahead variant, which turns before reaching the wall).
    probe : m, the shortest step tested, so a tiny ``dt`` still sees a wall.
    max_dt : s, a larger ``dt`` is clamped to it (motion per step is bounded;
        the lost time is not made up).
    arrival : m, distance at which a goal counts as reached.
    turn_rate : rad/s, how fast agents turn towards their goal direction.
    """

    max_step: float = 0.5
    turn_step: float = math.radians(15.0)
    look_ahead: int = 2
    probe: float = 0.4
    max_dt: float = 0.25
    arrival: float = 3.0
    turn_rate: float = math.radians(240.0)

    def __post_init__(self) -> None:
        for name in ("max_step", "turn_step", "probe", "max_dt", "arrival", "turn_rate"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise InvalidValueError(f"NavigationSettings.{name} must be a positive number, got {value!r}")
        if not isinstance(self.look_ahead, int) or not 1 <= self.look_ahead <= 8:
            raise InvalidValueError(f"NavigationSettings.look_ahead must be an integer in 1..8, got {self.look_ahead!r}")
        if self.turn_step > math.pi:
            raise InvalidValueError("NavigationSettings.turn_step must be at most pi")

    def clamp_dt(self, dt: float) -> float:
        """The ``dt`` the navigation systems use: ``min(dt, max_dt)``."""
        return min(float(dt), self.max_dt)
