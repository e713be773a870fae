"""A user plugin written outside the engine's packages, as a user would.

It adds a ``mood`` column, a ``MoodSettings`` resource and a system that
lets moods decay towards zero after the walkers moved.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from components import Column
from engine import Phase, System, World
from systems.random_walk import RandomWalk

MOOD = Column("mood", np.float32, (), 1.0, "happiness, 0..1 (dimensionless)")


@dataclass
class MoodSettings:
    decay_per_s: float = 0.5


class MoodDecay(System):
    phase = Phase.SIMULATE
    after = (RandomWalk,)
    reads = ("mood",)
    writes = ("mood",)
    needs = (MoodSettings,)

    def run(self, dt: float) -> None:
        mood = self.world.agents["mood"]
        mood *= np.float32(np.exp(-self.world.resource(MoodSettings).decay_per_s * dt))


@dataclass
class MoodPlugin:
    decay_per_s: float = 0.5

    def build(self, world: World) -> None:
        world.declare(MOOD)
        world.insert(MoodSettings(self.decay_per_s))
        world.add_system(MoodDecay())
