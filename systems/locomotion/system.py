"""Locomotion: integrate the accepted steps and animate by distance walked.

Each agent moves by its ``step`` (per-agent speeds were applied when the
step was planned, and the walls and neighbours tested), takes its height
from the heightmap where that is a climbable step away (so it climbs
steps and platforms), records the distance walked and its velocity, and advances its walk
cycle by that distance over its template's cycle length (Gait: one for the
crowd, or one per template), so feet do not slide whatever the speed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from engine.city.heightmap import Heightmap
from engine.errors import InvalidValueError
from engine.system import Phase, System, optional
from systems.inter_collision import InterCollision
from systems.locomotion.kernels import walk
from systems.navigation_settings import NavigationSettings


@dataclass(frozen=True)
class Gait:
    """Metres walked per animation cycle (0: no walk cycle): ``cycle_length`` for every agent, or ``per_template``,
    one per template of the crowd, picked by the agent's ``template`` column (each body its own stride)."""

    cycle_length: float = 1.3
    per_template: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "per_template", tuple(float(c) for c in self.per_template))
        for length in (self.cycle_length, *self.per_template):
            if not (length >= 0 and length < float("inf")):
                raise InvalidValueError(f"cycle_length must be finite and >= 0, got {length}")

    def inverse_cycles(self) -> np.ndarray:
        """(T,) float64: cycles per metre of each template (one entry without per-template cycles)."""
        lengths = np.asarray(self.per_template or (self.cycle_length,), np.float64)
        return np.divide(1.0, lengths, out=np.zeros_like(lengths), where=lengths > 0)


class Locomotion(System):
    """Apply steps, follow the ground, advance the walk cycle."""

    phase = Phase.SIMULATE
    after = (InterCollision,)
    reads = ("position", "step", "anim_phase", optional("template"))
    writes = ("position", "moved", "velocity", "anim_phase")
    needs = (Heightmap, Gait, NavigationSettings)

    _none = np.zeros(0, np.int32)

    def run_if(self) -> bool:
        return self.world.agents.count > 0

    def run(self, dt: float) -> None:
        agents, hm, gait = self.world.agents, self.world.resource(Heightmap), self.world.resource(Gait)
        template = agents["template"] if gait.per_template and "template" in agents else self._none
        settings = self.world.resource(NavigationSettings)
        dt = settings.clamp_dt(dt)
        walk(agents["position"], agents["step"], agents["moved"], agents["velocity"], agents["anim_phase"],
             hm.grid, gait.inverse_cycles(), template, settings.max_step, dt, settings.smoothing)
