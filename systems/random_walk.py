"""Random walk inside a rectangular arena.

Each step an agent's heading changes by a normal increment of standard
deviation ``turn_rate * sqrt(dt)`` (a Brownian heading), it walks
``speed * dt`` along its heading, and it is reflected off the arena's walls
(the position mirrored back inside, the heading mirrored about the wall).
It is the placeholder mover of scenes without a city and a workload for
benchmarks; real navigation lives in the navigation systems.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from components.agent import HEADING, POSITION
from components.motion import SPEED
from engine.errors import InvalidValueError
from engine.system import Phase, System
from engine.world import World


@dataclass(frozen=True)
class Arena:
    """Axis-aligned walking area on the ground plane, metres."""

    x_min: float = -50.0
    x_max: float = 50.0
    z_min: float = -50.0
    z_max: float = 50.0

    def __post_init__(self) -> None:
        values = (self.x_min, self.x_max, self.z_min, self.z_max)
        if not all(np.isfinite(values)) or self.x_max <= self.x_min or self.z_max <= self.z_min:
            raise InvalidValueError(f"arena bounds {values} must be finite with max > min")


def reflect(position: np.ndarray, heading: np.ndarray, arena: Arena) -> None:
    """Mirror agents outside ``arena`` back in, in place.

    position : (n, 3) float32; heading : (n,) float32, radians.
    A position more than one arena width outside is clamped to the wall.
    """
    for axis, lo, hi in ((0, arena.x_min, arena.x_max), (2, arena.z_min, arena.z_max)):
        coord = position[:, axis]
        low, high = coord < lo, coord > hi
        coord[low] = np.minimum(2 * lo - coord[low], hi)
        coord[high] = np.maximum(2 * hi - coord[high], lo)
        # forward = (sin h, cos h): mirroring x negates sin (h -> -h), mirroring z negates cos (h -> pi - h)
        crossed = low | high
        heading[crossed] = -heading[crossed] if axis == 0 else np.float32(np.pi) - heading[crossed]
    np.remainder(heading, np.float32(2 * np.pi), out=heading)


class RandomWalk(System):
    """Brownian-heading walkers bouncing inside the :class:`Arena`."""

    phase = Phase.SIMULATE
    reads = ("position", "heading", "speed")
    writes = ("position", "heading")
    needs = (Arena,)

    def __init__(self, turn_rate: float = 1.0) -> None:
        if not np.isfinite(turn_rate) or turn_rate < 0:
            raise InvalidValueError(f"turn_rate must be finite and >= 0, got {turn_rate!r}")
        self.turn_rate = float(turn_rate)

    def run_if(self) -> bool:
        return self.world.agents.count > 0

    def run(self, dt: float) -> None:
        agents = self.world.agents
        position, heading, speed = agents["position"], agents["heading"], agents["speed"]
        noise = self.world.rng.standard_normal(agents.count, dtype=np.float32)
        heading += noise * np.float32(self.turn_rate * np.sqrt(dt))
        step = speed * np.float32(dt)
        position[:, 0] += step * np.sin(heading)
        position[:, 2] += step * np.cos(heading)
        reflect(position, heading, self.world.resource(Arena))


@dataclass
class RandomWalkPlugin:
    """Adds an :class:`Arena` and :class:`RandomWalk` walkers with a speed column."""

    arena: Arena = Arena()
    turn_rate: float = 1.0

    def build(self, world: World) -> None:
        world.declare(SPEED)
        world.insert(self.arena)
        world.add_system(RandomWalk(self.turn_rate))

    def spawn(self, world: World, n: int) -> np.ndarray:
        """Spawn ``n`` walkers uniformly in the arena with random headings; return ids."""
        a, rng = self.arena, world.rng
        position = np.zeros((n, 3), np.float32)
        position[:, 0] = rng.uniform(a.x_min, a.x_max, n)
        position[:, 2] = rng.uniform(a.z_min, a.z_max, n)
        return world.spawn(n, position=position, heading=rng.uniform(0, 2 * np.pi, n), speed=rng.uniform(1.0, 1.6, n))
