"""Inter-collision grid: agents do not walk into each other.

The thesis' inter-collision map: a grid of cells (about one body wide)
holding the id of the agent in each cell. An agent does not enter a cell
held by another (nor, with look-ahead, one held a step further), and an
agent does not come closer to a neighbour that is already nearer than the
sum of their radii. Refused steps try small side-steps (rotated, checked
on the heightmap) before being cancelled. Agents are resolved one by one
inside 8 m tiles, the tiles of one of four colours in parallel (a tile
apart, their agents cannot interact), and the order inside a tile
alternates every step so no agent always goes first.

Agents sharing a cell at the start (all spawned in one spot) are not all
registered: the lowest row holds the cell and the others become visible
as soon as they step into a free cell.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from engine.city.heightmap import Heightmap
from engine.errors import InvalidValueError
from engine.system import Phase, System
from systems.heightmap_avoidance import HeightmapAvoidance
from systems.inter_collision.kernels import register, resolve
from systems.navigation_settings import NavigationSettings


@dataclass
class CollisionGrid:
    """Occupancy grid (nz, nx) int32 of rows, -1 for empty, cells of ``cell`` metres from (x0, z0)."""

    x0: float
    z0: float
    cell: float
    nz: int
    nx: int
    sidestep: np.ndarray = field(default_factory=lambda: np.radians([35.0, 70.0]))
    look_ahead: bool = False
    tile: float = 8.0  # m; tiles of one colour are resolved in parallel, a tile apart
    cells: np.ndarray = field(init=False, repr=False)
    held: np.ndarray = field(init=False, repr=False)  # (capacity,) flat cells written, for clearing
    order: np.ndarray = field(init=False, repr=False)
    done: np.ndarray = field(init=False, repr=False)
    cancelled: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.cell) and self.cell > 0) or self.nz < 1 or self.nx < 1:
            raise InvalidValueError(f"collision grid needs cell > 0 and a positive size, got {self.cell}, "
                                    f"{self.nz} x {self.nx}")
        self.cells = np.full((self.nz, self.nx), -1, np.int32)
        self.held = np.full(0, -1, np.int64)
        self.order = np.empty(0, np.int64)  # scratch of the sweep, grown with the store
        self.done = np.empty(0, np.uint8)
        if not self.tile >= 4.0:
            raise InvalidValueError(f"collision tiles must be at least 4 m (agents interact over ~2 m), got {self.tile}")
        self.tiles = (max(1, math.ceil(self.nz * self.cell / self.tile)), max(1, math.ceil(self.nx * self.cell / self.tile)))
        self.starts = np.zeros(4 * self.tiles[0] * self.tiles[1] + 1, np.int64)
        self.sidestep = np.asarray(self.sidestep, np.float64).reshape(-1)

    @classmethod
    def covering(cls, hm: Heightmap, cell: float, **options) -> CollisionGrid:
        """A grid over the heightmap's area."""
        nz, nx = hm.shape
        return cls(hm.x0, hm.z0, cell, max(1, math.ceil(nz * hm.cell / cell)),
                   max(1, math.ceil(nx * hm.cell / cell)), **options)


class InterCollision(System):
    """Refuse or deflect planned steps that would run agents into each other."""

    phase = Phase.SIMULATE
    after = (HeightmapAvoidance,)
    reads = ("position", "step", "heading", "radius")
    writes = ("step", "heading")
    needs = (Heightmap, NavigationSettings)
    needs_mut = (CollisionGrid,)

    def run_if(self) -> bool:
        return self.world.agents.count > 0

    def run(self, dt: float) -> None:
        agents, grid = self.world.agents, self.world.resource(CollisionGrid)
        hm, s = self.world.resource(Heightmap), self.world.resource(NavigationSettings)
        inv = 1.0 / grid.cell
        if grid.held.size < agents.count:  # grow with the store; old entries still get cleared
            grid.held = np.concatenate([grid.held, np.full(agents.capacity - grid.held.size, -1, np.int64)])
            grid.order = np.empty(agents.capacity, np.int64)
            grid.done = np.empty(agents.capacity, np.uint8)
        position = agents["position"]
        order, done = grid.order[: agents.count], grid.done[: agents.count]
        register(position, grid.cells, grid.held, grid.x0, grid.z0, inv, 1.0 / grid.tile, *grid.tiles, order,
                 grid.starts)
        grid.cancelled = resolve(position, agents["step"], agents["heading"], agents["radius"], grid.cells,
                                 grid.held, order, grid.starts, done, grid.x0, grid.z0, inv, hm.heights, hm.x0, hm.z0, 1.0 / hm.cell, s.max_step,
                                 grid.sidestep, self.world.frame % 2 == 1, grid.look_ahead)
