"""Crowd metrics, cheap enough for every step: collisions, separation, progress, stuck agents.

- ``inside_buildings``: agents on a cell that is not walkable (must be 0);
- ``outside_map``: agents off the heightmap (must be 0);
- ``overlapping_pairs``: pairs closer than the sum of their radii;
- ``min_separation``: smallest centre distance over the sum of radii
  among neighbouring pairs (>= 1 means no overlap; pairs farther apart
  than one neighbour cell are not examined, so values above that are
  reported as the cell's reach);
- ``stuck``: agents that did not move in the last step;
- ``mean_progress``: mean decrease of the walking distance to the goal
  since the previous call, over the distance the agent could have walked
  (1 = straight along the flow field; agents whose goal changed in between
  are left out; first call: nan).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from engine.city.heightmap import Heightmap
from engine.world import World
from systems.goals import FlowField


@nb.njit(cache=True)
def neighbour_pairs(x, z, radius, cell):
    """(pairs closer than r_i + r_j, min d / (r_i + r_j)) using a sorted cell hash; cell >= max r_i + r_j."""
    n = x.shape[0]
    if n < 2:
        return 0, np.inf
    xmin, zmin = x.min(), z.min()
    ci = ((z - zmin) / cell).astype(np.int64)
    cj = ((x - xmin) / cell).astype(np.int64)
    width = cj.max() + 3
    key = (ci + 1) * width + (cj + 1)
    order = np.argsort(key)
    sorted_keys = key[order]
    overlaps, best = 0, np.inf
    for a in range(n):
        r = order[a]
        for di in range(-1, 2):
            for dj in range(-1, 2):
                k = key[r] + di * width + dj
                lo = np.searchsorted(sorted_keys, k)
                b = lo
                while b < n and sorted_keys[b] == k:
                    o = order[b]
                    if o > r:
                        d = math.sqrt((x[r] - x[o]) ** 2 + (z[r] - z[o]) ** 2)
                        s = d / (radius[r] + radius[o])
                        if s < 1.0:
                            overlaps += 1
                        if s < best:
                            best = s
                    b += 1
    return overlaps, best


def neighbour_pairs_reference(x, z, radius):
    """Brute force over all pairs (small n only)."""
    d = np.hypot(x[:, None] - x[None], z[:, None] - z[None])
    s = d / (radius[:, None] + radius[None])
    iu = np.triu_indices(len(x), 1)
    return int((s[iu] < 1.0).sum()), float(s[iu].min()) if len(iu[0]) else math.inf


def measure(x, z, radius, moved, goal, speed, elapsed, distance_before, hm: Heightmap, walkable: np.ndarray,
            field: FlowField) -> tuple[dict[str, float], np.ndarray]:
    """Metrics of positions x, z (n,) float64; returns (metrics, walking distances (n,) for the next call).

    radius, moved, speed (n,); goal (n,) int; ``distance_before`` (n,), nan
    for agents to leave out (their goal changed), or None (progress is nan);
    ``elapsed`` seconds since it was taken.
    """
    n = len(x)
    i, j = hm.cell_of(x, z)
    on_map = (i >= 0) & (i < hm.shape[0]) & (j >= 0) & (j < hm.shape[1])
    inside = np.zeros(n, bool)
    inside[on_map] = ~walkable[i[on_map], j[on_map]]
    radius = np.asarray(radius, np.float64)
    reach = 2.0 * float(radius.max()) if n else 1.0
    overlaps, separation = neighbour_pairs(x, z, radius, reach)
    distance = field.distance_at(goal, x, z)
    progress = math.nan
    if distance_before is not None and n:
        with np.errstate(invalid="ignore"):
            gain = (distance_before - distance) / (np.asarray(speed, np.float64) * max(elapsed, 1e-12))
        valid = np.isfinite(gain)
        if valid.any():
            progress = float(np.clip(gain[valid], -1.5, 1.5).mean())
    return {
        "agents": n,
        "inside_buildings": int(inside.sum()),
        "outside_map": int((~on_map).sum()),
        "overlapping_pairs": int(overlaps),
        "min_separation": float(min(separation, 1e9)),
        "stuck": int((np.asarray(moved) == 0).sum()),
        "mean_progress": progress,
    }, distance


class CrowdMetrics:
    """The metrics of the module docstring for one world; remembers distances between calls for progress."""

    def __init__(self, world: World) -> None:
        self.world = world
        self._last: tuple[np.ndarray, np.ndarray, np.ndarray, float] | None = None

    def __call__(self) -> dict[str, float]:
        from systems.navigation import Walkable

        world, agents = self.world, self.world.agents
        pos = agents["position"]
        before, elapsed = None, 0.0
        if self._last is not None:
            ids, distance, goal_before, time_before = self._last
            alive = agents.is_alive(ids)
            rows = agents.rows_of(ids[alive])
            same_goal = agents["goal"][rows] == goal_before[alive]
            before = np.full(agents.count, np.nan, np.float32)
            before[rows[same_goal]] = distance[alive][same_goal]
            elapsed = world.time - time_before
        metrics, distance = measure(pos[:, 0].astype(np.float64), pos[:, 2].astype(np.float64), agents["radius"],
                                    agents["moved"], agents["goal"], agents["speed"], elapsed, before,
                                    world.resource(Heightmap), world.resource(Walkable).mask,
                                    world.resource(FlowField))
        self._last = (agents.ids.copy(), distance, agents["goal"].copy(), world.time)
        return metrics
