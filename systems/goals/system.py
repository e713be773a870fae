"""Goals: agents walk towards destinations along flow fields and pick new ones on arrival.

A :class:`FlowField` holds, for each of k goal positions, the walking
distance from every walkable cell (Dijkstra, 8-connected, no corner
cutting) and the heading towards the lowest neighbour. Each step the
:class:`Goals` system turns every agent towards its field's heading (at
most ``turn_rate * dt``), and gives agents within ``arrival`` of their goal
another goal drawn from the world's generator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from engine.city.heightmap import Heightmap
from engine.errors import InvalidValueError
from engine.system import Phase, System
from systems.goals.kernels import descent_headings, distance_field, steer
from systems.navigation_settings import NavigationSettings


@dataclass
class FlowField:
    """Per-goal distance (k, nz, nx) and heading (k, nz, nx) fields on a grid of ``cell`` metres."""

    goals_xz: np.ndarray  # (k, 2) float64, local
    distance: np.ndarray  # (k, nz, nx) float32, m; inf where unreachable
    heading: np.ndarray  # (k, nz, nx) float32, rad; NaN at goals and where unreachable
    x0: float
    z0: float
    cell: float

    @property
    def count(self) -> int:
        return len(self.goals_xz)

    def distance_at(self, goal: np.ndarray, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Walking distance (n,) float32 of points to their goals; inf outside the map or unreachable."""
        nz, nx = self.distance.shape[1:]
        i = np.floor((np.asarray(z, np.float64) - self.z0) / self.cell).astype(np.int64)
        j = np.floor((np.asarray(x, np.float64) - self.x0) / self.cell).astype(np.int64)
        inside = (i >= 0) & (i < nz) & (j >= 0) & (j < nx)
        out = np.full(len(i), np.inf, np.float32)
        out[inside] = self.distance[np.asarray(goal)[inside], i[inside], j[inside]]
        return out


def coarse_walkable(walkable: np.ndarray, factor: int) -> np.ndarray:
    """Walkable mask pooled by ``factor``: a coarse cell is walkable if any fine cell is."""
    if factor == 1:
        return walkable
    nz, nx = walkable.shape
    cz, cx = -(-nz // factor), -(-nx // factor)
    padded = np.zeros((cz * factor, cx * factor), bool)
    padded[:nz, :nx] = walkable
    return padded.reshape(cz, factor, cx, factor).any(axis=(1, 3))


def build_flow_field(hm: Heightmap, walkable: np.ndarray, goals_xz: np.ndarray, factor: int = 1) -> FlowField:
    """Flow fields for goal positions (k, 2) on the heightmap grid pooled by ``factor``."""
    goals_xz = np.asarray(goals_xz, np.float64).reshape(-1, 2)
    if len(goals_xz) == 0 or not np.isfinite(goals_xz).all():
        raise InvalidValueError("a flow field needs at least one finite goal position")
    mask = coarse_walkable(walkable, factor)
    cell = hm.cell * factor
    nz, nx = mask.shape
    distance = np.empty((len(goals_xz), nz, nx), np.float32)
    heading = np.empty_like(distance)
    for g, (gx, gz) in enumerate(goals_xz):
        i, j = int((gz - hm.z0) // cell), int((gx - hm.x0) // cell)
        if not (0 <= i < nz and 0 <= j < nx and mask[i, j]):
            raise InvalidValueError(f"goal {g} at ({gx:.2f}, {gz:.2f}) is not on a walkable cell")
        distance_field(mask, i, j, cell, distance[g])
        descent_headings(distance[g], mask, heading[g])
    return FlowField(goals_xz, distance, heading, hm.x0, hm.z0, cell)


class Goals(System):
    """Steer agents along their goal's flow field; new goals on arrival."""

    phase = Phase.SIMULATE
    reads = ("position", "heading", "goal")
    writes = ("heading", "goal")
    needs = (FlowField, NavigationSettings)

    def setup(self, world) -> None:
        self._arrived = np.zeros(0, bool)

    def run_if(self) -> bool:
        return self.world.agents.count > 0

    def run(self, dt: float) -> None:
        agents, field = self.world.agents, self.world.resource(FlowField)
        settings = self.world.resource(NavigationSettings)
        if self._arrived.size < agents.count:
            self._arrived = np.zeros(agents.capacity, bool)
        arrived = self._arrived[: agents.count]
        max_turn = settings.turn_rate * settings.clamp_dt(dt)
        bad = steer(agents["position"], agents["heading"], agents["goal"], field.goals_xz, field.heading,
                    field.x0, field.z0, 1.0 / field.cell, settings.arrival, max_turn, arrived)
        if bad:
            goal = agents["goal"]
            rows = np.flatnonzero((goal < 0) | (goal >= field.count))
            raise InvalidValueError(f"agents {agents.ids_of(rows[:5]).tolist()} have goals "
                                    f"{goal[rows[:5]].tolist()} outside 0..{field.count - 1} ({len(rows)} in all)")
        rows = np.flatnonzero(arrived)
        if rows.size and field.count > 1:
            goal = agents["goal"]
            goal[rows] = (goal[rows] + 1 + self.world.rng.integers(0, field.count - 1, rows.size)) % field.count
