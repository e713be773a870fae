"""A faulty user plugin, for the fault tests: from the third step on it writes NaN into one agent's position."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from engine import Phase, System, World


class Poison(System):
    phase = Phase.SIMULATE
    after = ("Locomotion",)
    writes = ("position",)

    def run(self, dt: float) -> None:
        if self.world.frame >= 2 and self.world.agents.count:
            self.world.agents["position"][0, 0] = np.nan


@dataclass
class PoisonPlugin:
    def build(self, world: World) -> None:
        world.add_system(Poison())
