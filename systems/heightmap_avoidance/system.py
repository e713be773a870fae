"""Heightmap collision avoidance: the thesis' rule for walking among buildings.

Before each step an agent compares its height with the height where the
step would take it; a difference above ``max_step`` refuses the step and
the heading turns by ``turn_step``, alternately left and right, until a
free direction is found (up to half a turn). The step itself is tested
first; with ``look_ahead`` > 1 each further probe (``probe`` m at least,
so a tiny ``dt`` still sees the wall) is taken from the previous predicted
position, so agents turn before they reach a wall. Agents with no free direction (boxed in) stay
put with their heading unchanged. The planned displacement goes to the
``step`` column; the inter-collision grid may still refuse it.
"""

from __future__ import annotations

import math

from engine.city.heightmap import Heightmap
from engine.system import Phase, System
from systems.goals import Goals
from systems.heightmap_avoidance.kernels import avoid_heights
from systems.navigation_settings import NavigationSettings


class HeightmapAvoidance(System):
    """Plan steps that never climb more than ``max_step``."""

    phase = Phase.SIMULATE
    after = (Goals,)
    reads = ("position", "heading", "speed")
    writes = ("heading", "step")
    needs = (Heightmap, NavigationSettings)

    def run_if(self) -> bool:
        return self.world.agents.count > 0

    def run(self, dt: float) -> None:
        agents, hm = self.world.agents, self.world.resource(Heightmap)
        s = self.world.resource(NavigationSettings)
        turns = 2 * int(math.pi / s.turn_step) + 1
        avoid_heights(agents["position"], agents["heading"], agents["speed"], agents["step"], hm.heights,
                      hm.x0, hm.z0, 1.0 / hm.cell, s.clamp_dt(dt), s.max_step, s.turn_step, turns, s.probe,
                      s.look_ahead)
