"""Heightmap collision avoidance: the thesis' rule for walking among buildings, against exact walls.

Before each step an agent tests the way ahead; a blocked way is turned
by ``turn_step``, alternately left and right, until a free direction is
found (up to half a turn), and the step goes that way (the agent's
``bearing`` stays the goals system's, which steers it again each step;
its body turns to the way it walks: :mod:`systems.facing`). The thesis tests the height
where the step would land on the heightmap; here the test is the body's
disc swept along the step against navigation's :class:`Walls` (the
footprints' exact edges, or the heightmap's blocked cells in a mesh city),
so no part of a body enters a wall and thin walls and narrow openings
are as they are. With ``look_ahead`` > 1 the sweep runs ``look_ahead - 1``
probes further (``probe`` m at least, so a tiny ``dt`` still sees the
wall) and agents turn before they reach a wall; when no direction is free
that far, the step alone is tested. Agents with no free direction (boxed
in) stay put. The planned displacement goes
to the ``step`` column; the inter-collision grid may still change it.
"""

from __future__ import annotations

import math

from engine.city.walls import Walls
from engine.system import Phase, System
from systems.goals import Goals
from systems.heightmap_avoidance.kernels import avoid_walls
from systems.navigation_settings import NavigationSettings


class HeightmapAvoidance(System):
    """Plan steps whose swept body never touches a wall."""

    phase = Phase.SIMULATE
    after = (Goals,)
    reads = ("position", "bearing", "speed", "radius")
    writes = ("step",)
    needs = (Walls, NavigationSettings)

    def run_if(self) -> bool:
        return self.world.agents.count > 0

    def run(self, dt: float) -> None:
        agents, walls = self.world.agents, self.world.resource(Walls)
        s = self.world.resource(NavigationSettings)
        turns = 2 * int(math.pi / s.turn_step) + 1
        avoid_walls(agents["position"], agents["bearing"], agents["speed"], agents["radius"], agents["step"],
                    walls.grid, s.clamp_dt(dt), s.turn_step, turns, s.probe, s.look_ahead)
