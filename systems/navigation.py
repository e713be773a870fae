"""The navigation plugin: a city, its heightmap and the four walking systems.

``NavigationPlugin(city).build(world)`` declares the walking columns,
makes the heightmap (footprints rasterised on the CPU; a mesh city drawn
top-down on the GPU, the thesis' way), the walkable mask, flow fields to
``goals`` destinations and the inter-collision grid, and adds the systems
in their order: SpatialSort (rows in city order, every 16 steps) ->
Goals -> HeightmapAvoidance -> InterCollision -> Locomotion. ``spawn`` scatters agents over free walkable cells;
``place`` puts agents at given positions, moving any that fall inside a
building (or off the map) to the centre of the nearest walkable cell.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from components.motion import RADIUS, SPEED
from components.navigation import ANIM_PHASE, GOAL, MOVED, STEP
from engine.city.heightmap import Heightmap, geometry_heightmap, nearest_walkable, walkable_mask
from engine.city.model import City
from engine.city.procedural import make_city
from engine.errors import InvalidValueError
from engine.world import World
from systems.goals import FlowField, Goals, build_flow_field
from systems.heightmap_avoidance import HeightmapAvoidance
from systems.inter_collision import CollisionGrid, InterCollision
from systems.locomotion import Gait, Locomotion
from systems.navigation_settings import NavigationSettings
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
    heightmap: str = "auto"
    goals: int = 8
    flow_factor: int = 1
    grid_cell: float = 0.62  # a little over two default radii: agents spawned on cell centres do not touch
    cycle_length: float = 1.3
    settings: NavigationSettings = field(default_factory=NavigationSettings)

    def build(self, world: World) -> None:
        city = self.city if self.city is not None else make_city(seed=world.seed)
        self.city = city
        world.declare(SPEED, RADIUS, GOAL, STEP, MOVED, ANIM_PHASE)
        hm = geometry_heightmap(city, self.cell, self.heightmap)
        walkable = walkable_mask(hm, self.settings.max_step)
        goals_xz = self._pick_goals(world, hm, walkable)
        world.insert(city)
        world.insert(hm)
        world.insert(Walkable(walkable))
        world.insert(self.settings)
        field = build_flow_field(hm, walkable, goals_xz, self.flow_factor)
        world.insert(field)
        world.agents.constrain("goal", 0, field.count - 1)  # a goal indexes the flow fields: checked on input
        world.insert(CollisionGrid.covering(hm, self.grid_cell))
        world.insert(Gait(self.cycle_length))
        for system in (SpatialSort(), Goals(), HeightmapAvoidance(), InterCollision(), Locomotion()):
            world.add_system(system)

    def _pick_goals(self, world: World, hm: Heightmap, walkable: np.ndarray) -> np.ndarray:
        """``goals`` walkable cell centres, spread by farthest-point sampling from a random start."""
        if self.goals < 1:
            raise InvalidValueError(f"goals must be >= 1, got {self.goals}")
        cells = np.flatnonzero(walkable.ravel())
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
        """Spawn ``n`` agents at the centres of distinct walkable cells of the collision grid; return their ids."""
        hm, walkable = world.resource(Heightmap), world.resource(Walkable).mask
        grid = world.resource(CollisionGrid)
        gi, gj = np.meshgrid(np.arange(grid.nz), np.arange(grid.nx), indexing="ij")
        cx, cz = grid.x0 + (gj.ravel() + 0.5) * grid.cell, grid.z0 + (gi.ravel() + 0.5) * grid.cell
        hi, hj = hm.cell_of(cx, cz)
        inside = (hi >= 0) & (hi < hm.shape[0]) & (hj >= 0) & (hj < hm.shape[1])
        free = np.flatnonzero(inside)[walkable[hi[inside], hj[inside]]]
        if n > len(free):
            raise InvalidValueError(f"{n} agents do not fit on the {len(free)} walkable grid cells of this city")
        pick = world.rng.choice(free, size=n, replace=False)  # cell centres: one cell apart, none overlapping
        return self._spawn_at(world, cx[pick], cz[pick], speed, radius)

    def place(self, world: World, positions: np.ndarray, speed: tuple[float, float] = (1.3, 0.15),
              radius: float = 0.3) -> np.ndarray:
        """Spawn agents at local positions (n, 2 or 3); ones in buildings move to the nearest walkable cell."""
        positions = np.asarray(positions, np.float64)
        if positions.ndim != 2 or positions.shape[1] not in (2, 3):
            raise InvalidValueError(f"positions must be (n, 2) xz or (n, 3) xyz, got {positions.shape}")
        if not np.isfinite(positions).all():
            bad = int(np.flatnonzero(~np.isfinite(positions).all(axis=1))[0])
            raise InvalidValueError(f"position {bad} is not finite: {positions[bad]}")
        xz = positions[:, [0, 2]] if positions.shape[1] == 3 else positions
        fixed = nearest_walkable(world.resource(Heightmap), world.resource(Walkable).mask, xz[:, 0], xz[:, 1])
        return self._spawn_at(world, fixed[:, 0], fixed[:, 1], speed, radius)

    def _spawn_at(self, world, x, z, speed, radius) -> np.ndarray:
        n = len(x)
        hm, goals = world.resource(Heightmap), world.resource(FlowField)
        y = hm.sample(x, z)
        position = np.stack([x, np.where(np.isfinite(y), y, 0.0), z], axis=1)
        rng = world.rng
        speeds = np.clip(rng.normal(speed[0], speed[1], n), 0.5 * speed[0], 1.5 * speed[0])
        return world.spawn(n, position=position, heading=rng.uniform(0, 2 * np.pi, n), speed=speeds,
                           radius=radius, goal=rng.integers(0, goals.count, n), anim_phase=rng.uniform(0, 1, n))
