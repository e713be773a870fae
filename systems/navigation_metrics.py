"""Crowd metrics, measured against independent truths: exact footprints, true radii, stored positions.

Positions are the stored float32 values (as float64), radii the agents' own.

- ``inside_buildings``: agent centres inside a footprint taller than
  ``max_step`` (shapely point-in-polygon on the exact polygons; a mesh
  city, which has none, falls back to its heightmap's walkable cells);
- ``wall_crossings``: discs reaching more than 2 cm past a wall (centre
  closer to a footprint edge, or to the map's edge, than radius - 2 cm;
  shapely distances);
- ``outside_map``: centres off the heightmap;
- ``overlapping_pairs``: pairs closer than the sum of their radii;
- ``min_separation``: smallest centre distance over the sum of radii
  among neighbouring pairs (>= 1: no overlap; pairs farther apart than
  one neighbour cell are not examined, so larger values read as the
  cell's reach);
- ``stuck``: agents that moved (start to end, straight) less than 10% of
  their preferred distance ``speed * elapsed`` since :meth:`CrowdMetrics.mark`
  (agents spawned since are left out; nan before any mark);
- ``mean_progress``: mean decrease of the walking distance to the goal
  since the mark, over the distance the agent could have walked (1 =
  straight along the shortest path; distances from a plain, unweighted
  flow field of the same goals, not the one agents steer by; agents whose
  goal changed are left out).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np
import shapely

from engine.city.heightmap import Heightmap
from engine.city.model import City
from engine.world import World
from systems.goals import FlowField, build_flow_field
from systems.navigation_settings import NavigationSettings

STUCK_FRACTION = 0.1
WALL_TOLERANCE = 0.02  # m a disc may reach past a wall before it counts as crossing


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


class Footprints:
    """The tall footprints of a city as shapely geometry, for exact inside and wall-distance tests."""

    def __init__(self, city: City, hm: Heightmap, max_step: float) -> None:
        tall = [ring for ring, h in zip(city.footprints, city.heights) if h > max_step]
        self.exact = bool(tall) and not city.loaded_mesh
        self.polygons = np.array([shapely.Polygon(ring) for ring in tall] if self.exact else [], object)
        nz, nx = hm.shape
        edge = shapely.box(hm.x0, hm.z0, hm.x0 + nx * hm.cell, hm.z0 + nz * hm.cell).exterior
        self.walls = np.concatenate([shapely.get_exterior_ring(self.polygons), [edge]])
        self.polygon_tree = shapely.STRtree(self.polygons)
        self.wall_tree = shapely.STRtree(self.walls)

    def inside(self, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Bool (n,): the point is inside (or on) a tall footprint."""
        out = np.zeros(len(x), bool)
        if len(x) and len(self.polygons):
            points, _ = self.polygon_tree.query(shapely.points(x, z), predicate="intersects")
            out[points] = True
        return out

    def crossing(self, x: np.ndarray, z: np.ndarray, radius: np.ndarray, tolerance: float) -> np.ndarray:
        """Bool (n,): the disc reaches more than ``tolerance`` past a wall (centre nearer than r - tolerance)."""
        out = np.zeros(len(x), bool)
        reach = np.maximum(np.asarray(radius, np.float64) - tolerance, 0.0)
        if not len(x) or not reach.max() > 0:
            return out
        points = shapely.points(x, z)
        rows, walls = self.wall_tree.query(points, predicate="dwithin", distance=float(reach.max()))
        near = shapely.distance(points[rows], self.walls[walls]) < reach[rows]
        out[rows[near]] = True
        return out


@dataclass
class CrowdState:
    """What the metrics read of a crowd: ids (n,) int64, xz (n, 2) float64, goal (n,), radius (n,), speed (n,), time s.

    Any simulator's crowd can be measured by filling one (the benchmarks do for ORCA and JuPedSim).
    """

    ids: np.ndarray
    xz: np.ndarray
    goal: np.ndarray
    radius: np.ndarray
    speed: np.ndarray
    time: float

    @classmethod
    def of(cls, world: World) -> CrowdState:
        agents = world.agents
        return cls(agents.ids.copy(), agents["position"][:, [0, 2]].astype(np.float64), agents["goal"].copy(),
                   agents["radius"].astype(np.float64), agents["speed"].astype(np.float64), world.time)


class CrowdMetrics:
    """The metrics of the module docstring for one world's city; :meth:`mark` starts a window for stuck and
    progress. Both take the world's crowd, or any :class:`CrowdState` in the same city."""

    def __init__(self, world: World) -> None:
        from systems.navigation import Walkable

        self.world = world
        hm = world.resource(Heightmap)
        self.heightmap, self.walkable = hm, world.resource(Walkable).mask
        self.footprints = Footprints(world.resource(City), hm, world.resource(NavigationSettings).max_step)
        steering = world.resource(FlowField)
        factor = max(1, round(steering.cell / hm.cell))
        self.field = build_flow_field(hm, self.walkable, steering.goals_xz, factor)  # unweighted
        self._mark: tuple[CrowdState, np.ndarray] | None = None

    def mark(self, state: CrowdState | None = None) -> None:
        """Remember where everyone is now: the start of the stuck and progress window."""
        state = state or CrowdState.of(self.world)
        self._mark = (state, self.field.distance_at(state.goal, state.xz[:, 0], state.xz[:, 1]))

    def __call__(self, state: CrowdState | None = None) -> dict[str, float]:
        state = state or CrowdState.of(self.world)
        n = len(state.ids)
        x, z, radius = state.xz[:, 0], state.xz[:, 1], np.asarray(state.radius, np.float64)
        hm = self.heightmap
        i, j = hm.cell_of(x, z)
        on_map = (i >= 0) & (i < hm.shape[0]) & (j >= 0) & (j < hm.shape[1])
        if self.footprints.exact:
            inside = self.footprints.inside(x, z)
        else:
            inside = np.zeros(n, bool)
            inside[on_map] = ~self.walkable[i[on_map], j[on_map]]
        crossing = self.footprints.crossing(x, z, radius, WALL_TOLERANCE)
        reach = 2.0 * float(radius.max()) if n else 1.0
        overlaps, separation = neighbour_pairs(x, z, radius, max(reach, 1e-3))
        stuck, progress = math.nan, math.nan
        if self._mark is not None and n:
            before, distance0 = self._mark
            elapsed = state.time - before.time
            common, now_rows, then_rows = np.intersect1d(state.ids, before.ids, return_indices=True)
            if elapsed > 0 and common.size:
                preferred = np.asarray(state.speed, np.float64)[now_rows] * elapsed
                moved = np.hypot(*(state.xz[now_rows] - before.xz[then_rows]).T)
                stuck = int((moved < STUCK_FRACTION * preferred).sum())
                same = state.goal[now_rows] == before.goal[then_rows]
                rows = now_rows[same]
                now = self.field.distance_at(state.goal[rows], x[rows], z[rows])
                with np.errstate(invalid="ignore"):
                    gain = (distance0[then_rows[same]] - now) / preferred[same]
                gain = gain[np.isfinite(gain)]
                if gain.size:
                    progress = float(np.clip(gain, -1.5, 1.5).mean())
        return {
            "agents": n,
            "inside_buildings": int(inside.sum()),
            "wall_crossings": int(crossing.sum()),
            "outside_map": int((~on_map).sum()),
            "overlapping_pairs": int(overlaps),
            "min_separation": float(min(separation, 1e9)),
            "stuck": stuck,
            "mean_progress": progress,
        }
