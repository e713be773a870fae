"""The navigation plugin: a city, its heightmap, its walls and the walking systems.

``NavigationPlugin(city).build(world)`` declares the walking columns,
makes the heightmap (footprints rasterised on the CPU; a mesh city drawn
top-down on the GPU, the thesis' way), the walkable mask, the walls
(exact footprint edges, see :mod:`engine.city.walls`), flow fields to
``goals`` destinations (their paths kept off walls where there is room:
steps within ``wall_keep`` m of a wall cost up to ``1 + wall_cost`` times
more) and the inter-collision grid, and adds the systems in their order:
SpatialSort (rows in city order, every 16 steps) -> Congestion (routes
round crowds) -> Goals ->
HeightmapAvoidance -> InterCollision -> Locomotion -> Facing. An agent
plans along its ``bearing`` (its goal's way) and its body's ``heading``
(what the renderers draw) turns to the way it does walk
(:mod:`systems.facing`); both start at the same random angle when the
plugin spawns or places agents. ``spawn`` scatters
agents over a lattice of points a body apart, clear of every wall;
``place`` puts agents at given positions, moving any that are in a
building, off the map or closer to a wall than their radius to the
nearest cell centre that is clear.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from components.motion import RADIUS, SPEED
from components.navigation import ANIM_PHASE, BEARING, GOAL, MOVED, STEERING, STEP, VELOCITY, WAITED
from engine.city.heightmap import Heightmap, clearance, geometry_heightmap, nearest_walkable, walkable_mask
from engine.city.model import City
from engine.city.procedural import make_city
from engine.city.walls import Walls, build_walls
from engine.errors import InvalidValueError
from engine.world import World
from systems.congestion import MAX_SLOWDOWN, Congestion
from systems.facing import Facing
from systems.goals import FlowField, Goals, build_flow_field
from systems.goals.kernels import MAX_COST_RATIO
from systems.heightmap_avoidance import HeightmapAvoidance
from systems.inter_collision import CollisionGrid, InterCollision
from systems.locomotion import Gait, Locomotion
from systems.navigation_settings import NavigationSettings, overrides_of
from systems.spatial_sort import SpatialSort


@dataclass
class Walkable:
    """Bool mask (nz, nx) of the heightmap cells agents may stand on."""

    mask: np.ndarray


@dataclass
class NavigationPlugin:
    """City navigation: resources and systems (see the module docstring)."""

    city: City | None = None
    cell: float = 0.5
    heightmap: str | Heightmap = "auto"  # "auto", "cpu", "gpu", or a ready Heightmap (hand-made terrain)
    goals: int = 8
    goal_points: np.ndarray | None = None  # (k, 2) local xz; given: these goals instead of ``goals`` picked ones
    flow_factor: int = 1
    grid_cell: float = 2.0  # m: the inter-collision grid's cells. The crowd depends on it only through the order
    # steps are resolved in (the steering is the same on any cell). 2 m cells step 1M agents in 0.88x the time of
    # 1 m ones at the same quality in the city (docs/report/settings_ab_grid_cell_1m_look_behind.txt), and the 40-a-side
    # counterflow jams on 3 of 40 seeds with them, 4 with 1 m cells (docs/report/counterflow_seeds.txt)
    wall_reach: float = 1.0  # m: radius plus swept length one wall-grid cell answers (longer ones scan rings)
    wall_keep: float = 1.0
    wall_cost: float = 2.0
    cycle_length: float = 1.3
    settings: NavigationSettings = field(default_factory=NavigationSettings)

    @classmethod
    def overrides(cls, items: list[str]) -> dict:
        """``NAME=VALUE`` strings (a command line's ``--plugin``) as overrides of the plugin's numbers
        (``grid_cell``, ``wall_cost``, ...); :class:`InvalidValueError` names an unknown name or a bad value (the
        values themselves are checked when the plugin builds)."""
        return overrides_of(cls, items, "--plugin", (int, float))

    def build(self, world: World) -> None:
        dearest = (1.0 + self.wall_cost) * (1.0 + (MAX_SLOWDOWN - 1.0) * self.settings.congestion)
        if not dearest <= MAX_COST_RATIO:  # checked before anything is inserted
            raise InvalidValueError(f"wall_cost {self.wall_cost!r} with NavigationSettings.congestion "
                                    f"{self.settings.congestion!r} makes a cell cost up to {dearest:g} times another's "
                                    f"(at most {MAX_COST_RATIO:g})")
        city = self.city if self.city is not None else make_city(seed=world.seed)
        self.city = city
        world.declare(SPEED, RADIUS, BEARING, GOAL, STEP, MOVED, VELOCITY, WAITED, STEERING, ANIM_PHASE)
        hm = (self.heightmap if isinstance(self.heightmap, Heightmap)
              else geometry_heightmap(city, self.cell, self.heightmap))
        walkable = walkable_mask(hm, self.settings.max_step)
        walls = build_walls(city, hm, walkable, self.settings.max_step, self.wall_reach)
        goals_xz = (self._pick_goals(world, hm, walkable) if self.goal_points is None
                    else np.asarray(self.goal_points, np.float64).reshape(-1, 2))
        world.insert(city)
        world.insert(hm)
        world.insert(walls)
        world.insert(Walkable(walkable))
        world.insert(self.settings)
        field = build_flow_field(hm, walkable, goals_xz, self.flow_factor, walls, self.wall_keep, self.wall_cost)
        world.insert(field)
        world.agents.constrain("goal", 0, field.count - 1)  # a goal indexes the flow fields: checked on input
        world.insert(CollisionGrid.covering(hm, self.grid_cell))
        world.insert(Gait(self.cycle_length))
        for system in (SpatialSort(), Congestion(), Goals(), HeightmapAvoidance(), InterCollision(), Locomotion(),
                       Facing()):
            world.add_system(system)

    def _pick_goals(self, world: World, hm: Heightmap, walkable: np.ndarray) -> np.ndarray:
        """``goals`` walkable cell centres in open ground, spread by farthest-point sampling from a random start.

        Open ground: at least half the city's largest clearance from any
        building (capped at 6 m), so the crowds meeting at a goal have room
        (squares rather than street corners).
        """
        if self.goals < 1:
            raise InvalidValueError(f"goals must be >= 1, got {self.goals}")
        room = np.where(walkable, clearance(hm, self.settings.max_step), 0.0)
        cells = np.flatnonzero((walkable & (room >= min(6.0, 0.5 * float(room.max())))).ravel())
        xs, zs = hm.centres()
        nx = hm.shape[1]
        pts = np.stack([xs[cells % nx], zs[cells // nx]], axis=1)
        sample = pts[world.rng.choice(len(pts), size=min(len(pts), 4096), replace=False)]
        chosen = [sample[0]]
        dist = np.linalg.norm(sample - chosen[0], axis=1)
        for _ in range(self.goals - 1):
            chosen.append(sample[int(np.argmax(dist))])
            dist = np.minimum(dist, np.linalg.norm(sample - chosen[-1], axis=1))
        return np.array(chosen)

    def spawn(self, world: World, n: int, speed: tuple[float, float] = (1.3, 0.15),
              radius: float = 0.3) -> np.ndarray:
        """Spawn ``n`` agents on distinct points of a lattice ``2 radius + 5 cm`` apart, clear of every wall;
        return their ids."""
        hm = world.resource(Heightmap)
        spacing = 2.0 * radius + 0.05
        nz, nx = hm.shape
        gi, gj = np.meshgrid(np.arange(int(nz * hm.cell / spacing)), np.arange(int(nx * hm.cell / spacing)),
                             indexing="ij")
        cx, cz = hm.x0 + (gj.ravel() + 0.5) * spacing, hm.z0 + (gi.ravel() + 0.5) * spacing
        free = np.flatnonzero(self._clear(world, cx, cz, radius))
        if n > len(free):
            raise InvalidValueError(f"{n} agents of radius {radius} m do not fit on the {len(free)} free points of "
                                    "this city")
        pick = world.rng.choice(free, size=n, replace=False)
        return self._spawn_at(world, cx[pick], cz[pick], speed, radius)

    def _clear(self, world: World, x: np.ndarray, z: np.ndarray, radius: float) -> np.ndarray:
        """Points (n,) on a walkable cell and at least ``radius`` from every wall.

        Also at least half a heightmap cell's diagonal: then the segment to
        the cell's centre crosses no wall, so the point is outside every
        building exactly when the centre is (the rasteriser's exact test).
        """
        hm, walkable = world.resource(Heightmap), world.resource(Walkable).mask
        i, j = hm.cell_of(x, z)
        on_map = (i >= 0) & (i < hm.shape[0]) & (j >= 0) & (j < hm.shape[1])
        ok = np.zeros(len(x), bool)
        ok[on_map] = walkable[i[on_map], j[on_map]]
        need = max(float(radius), hm.cell * 0.5 ** 0.5) + 1e-3
        ok[ok] = world.resource(Walls).distance(x[ok], z[ok], need) >= need
        return ok

    def place(self, world: World, positions: np.ndarray, speed: tuple[float, float] = (1.3, 0.15),
              radius: float = 0.3) -> np.ndarray:
        """Spawn agents at local positions (n, 2 or 3); ones in buildings, off the map or closer than ``radius``
        to a wall move to the nearest cell centre that is clear (several may share a point)."""
        positions = np.asarray(positions, np.float64)
        if positions.ndim != 2 or positions.shape[1] not in (2, 3):
            raise InvalidValueError(f"positions must be (n, 2) xz or (n, 3) xyz, got {positions.shape}")
        if not np.isfinite(positions).all():
            bad = int(np.flatnonzero(~np.isfinite(positions).all(axis=1))[0])
            raise InvalidValueError(f"position {bad} is not finite: {positions[bad]}")
        xz = positions[:, [0, 2]] if positions.shape[1] == 3 else positions
        hm = world.resource(Heightmap)
        xs, zs = hm.centres()
        cx, cz = np.meshgrid(xs, zs)
        clear_cells = self._clear(world, cx.ravel(), cz.ravel(), radius).reshape(hm.shape)
        if not clear_cells.any():
            raise InvalidValueError(f"no point of this city is {radius} m clear of its walls")
        fixed = xz.copy()
        bad = ~self._clear(world, xz[:, 0], xz[:, 1], radius)
        if bad.any():  # to its own cell's centre (clamped onto the map), then to the nearest clear one
            i, j = hm.cell_of(xz[bad, 0], xz[bad, 1])
            i, j = np.clip(i, 0, hm.shape[0] - 1), np.clip(j, 0, hm.shape[1] - 1)
            fixed[bad] = nearest_walkable(hm, clear_cells, xs[j], zs[i])
        return self._spawn_at(world, fixed[:, 0], fixed[:, 1], speed, radius)

    def _spawn_at(self, world, x, z, speed, radius) -> np.ndarray:
        n = len(x)
        hm, goals = world.resource(Heightmap), world.resource(FlowField)
        y = hm.sample(x, z)
        position = np.stack([x, np.where(np.isfinite(y), y, 0.0), z], axis=1)
        rng = world.rng
        speeds = np.clip(rng.normal(speed[0], speed[1], n), 0.5 * speed[0], 1.5 * speed[0])
        bearing = rng.uniform(0, 2 * np.pi, n)  # each body faces the way it first means to go
        return world.spawn(n, position=position, bearing=bearing, heading=bearing, speed=speeds,
                           radius=radius, goal=rng.integers(0, goals.count, n), anim_phase=rng.uniform(0, 1, n))
