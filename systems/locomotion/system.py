"""Locomotion: integrate the accepted steps and animate by distance walked.

Each agent moves by its ``step`` (per-agent speeds were applied when the
step was planned), takes its height from the heightmap (so it climbs
steps and platforms), records the distance walked, and advances its walk
cycle by that distance over the template's cycle length, so feet do not
slide whatever the speed.
"""

from __future__ import annotations

from dataclasses import dataclass

from engine.city.heightmap import Heightmap
from engine.errors import InvalidValueError
from engine.system import Phase, System
from systems.inter_collision import InterCollision
from systems.locomotion.kernels import walk
from systems.navigation_settings import NavigationSettings


@dataclass(frozen=True)
class Gait:
    """Metres walked per animation cycle of the crowd's template (0: no walk cycle)."""

    cycle_length: float = 1.3

    def __post_init__(self) -> None:
        if not (self.cycle_length >= 0 and self.cycle_length < float("inf")):
            raise InvalidValueError(f"cycle_length must be finite and >= 0, got {self.cycle_length}")


class Locomotion(System):
    """Apply steps, follow the ground, advance the walk cycle."""

    phase = Phase.SIMULATE
    after = (InterCollision,)
    reads = ("position", "step", "anim_phase")
    writes = ("position", "step", "moved", "anim_phase")
    needs = (Heightmap, Gait, NavigationSettings)

    def run_if(self) -> bool:
        return self.world.agents.count > 0

    def run(self, dt: float) -> None:
        agents, hm, gait = self.world.agents, self.world.resource(Heightmap), self.world.resource(Gait)
        inv_cycle = 1.0 / gait.cycle_length if gait.cycle_length > 0 else 0.0
        walk(agents["position"], agents["step"], agents["moved"], agents["anim_phase"], hm.heights, hm.x0, hm.z0,
             1.0 / hm.cell, inv_cycle, self.world.resource(NavigationSettings).max_step)
