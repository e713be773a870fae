"""Inter-collision grid: agents make way for each other and never overlap.

The thesis' inter-collision map, a grid of cells about a body wide, here
of cells several bodies wide (``NavigationPlugin.grid_cell``, 2 m)
holding any number of agents per cell (a cell list rebuilt each step by
one counting sort), searched as far as the largest radius and the
longest step need (so any radius works). Two passes:

1. **steer** (all agents in parallel, from the start positions): each
   planned step is turned away from neighbours it would touch (a short
   repulsion), sideways for neighbours it would meet within
   ``anticipation`` seconds at their current velocities (oncoming ones
   passed on the right, so counter-flows form lanes), and slowed to the
   free gap ahead over ``headway`` seconds (the collision-free speed
   model: followers yield instead of pushing), and a walker slowed by
   that gap turns to overtake where a side way lets it walk further;
   in a queue or a stream speeding up takes
   ``NavigationSettings.relaxation`` (slowing down, side-steps and steps
   among people coming the other way do not); in a dense crowd the
   nearest ``max_neighbours`` are weighed, none further than
   ``NavigationSettings.look_behind`` behind (so the choice is the same
   on any cell size); each agent looks round only
   every ``NavigationSettings.resteer`` steps (4: 0.13 s at 30 steps a
   second) and keeps its last turn and speed in between (the
   ``steering`` column), unless it was pushed apart or stepping aside;
2. **resolve** (one agent at a time inside 8 m tiles, the tiles of one of
   four colours in parallel, the colours met in one sweep down bands of
   rows of tiles): a step is kept only if the body's swept
   disc stays clear of the walls and of every neighbour (as it stands now,
   or where it has just stepped), measured on the float32 positions
   locomotion will store; else turned steps (right first) and half steps
   are tried; else it is cancelled. No pair that is apart ever overlaps;
   pairs that overlap already (spawned in one spot) only push each other
   apart, free of the test, so a heap of agents spreads at walking pace.
   The order inside a tile alternates every step.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from engine.city.heightmap import Heightmap
from engine.city.walls import Walls
from engine.errors import InvalidValueError
from engine.system import Phase, System, optional
from systems.goals import FlowField
from systems.heightmap_avoidance import HeightmapAvoidance
from systems.inter_collision.kernels import (CellList, GoalField, SteerRules, Tiling, register, resolve, steer,
                                             tile_bands)
from systems.navigation_settings import NavigationSettings


XZ = np.array([0, 2])  # the step's horizontal columns
INDEX = np.int32  # the cell list's keys, starts and rows: half the bytes of int64 for the kernels' lookups


def positive_length(value) -> bool:
    """Whether ``value`` is a finite number > 0 (numpy scalars too; anything else, NaN and inf: False)."""
    try:
        return math.isfinite(value) and value > 0
    except TypeError:
        return False


@nb.njit(cache=True)
def longest(values, columns):
    """Largest Euclidean norm over ``columns`` of the rows of ``values`` (n, k) (0 when empty)."""
    best = 0.0
    for r in range(values.shape[0]):
        s = 0.0
        for c in columns:
            s += np.float64(values[r, c]) ** 2
        best = max(best, s)
    return math.sqrt(best)


@dataclass
class CollisionGrid:
    """Cell list over (nz, nx) cells of ``cell`` metres from (x0, z0), in row-major cell order (``INDEX``
    integers: a grid of 2^31 cells or more, or a crowd of 2^31 rows, is refused), and the tiles the step
    resolution runs in parallel.

    tile : m, side of the tiles resolved in parallel (grown when a step's
        reach needs more, so tiles of one colour never interact).
    sidestep : rad, turns tried for a refused step (right, then left).
    angles : rad, directions the steering compares, from the planned one
        (first, 0) towards the right (> 0) and left (< 0); ``sides``: the
        ways a blocked agent may step aside.
    max_neighbours : neighbours the steering weighs per agent, the nearest
        of all it sees (a cap on its scratch and its cost).
    free_time : s of walking straight ahead that, free, keep a planned
        direction without comparing others; also how far ahead in time the
        compared directions are scored (how far the time gap lets one walk
        along each in that time). 2 s: against 1.5 s, lanes in counterflow
        and the ring's fit to Weidmann's curve come out better on three
        seeds at the same progress in the city, the bottleneck's flow as
        high (README, Measured; ``docs/report/free_time_sweep.txt``).
    """

    x0: float
    z0: float
    cell: float
    nz: int
    nx: int
    sidestep: np.ndarray = field(default_factory=lambda: np.radians([30.0, 60.0, 90.0]))
    angles: np.ndarray = field(default_factory=lambda: np.radians([0, 20, -20, 40, -40, 60, -60, 90, -90]))
    sides: np.ndarray = field(default_factory=lambda: np.radians([90, -90, 135, -135, 180, 45, -45]))
    tile: float = 8.0
    max_neighbours: int = 16
    free_time: float = 2.0
    cancelled: int = 0
    starts: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not positive_length(self.cell) or self.nz < 1 or self.nx < 1:
            raise InvalidValueError(f"collision grid needs cell > 0 and a positive size, got {self.cell}, "
                                    f"{self.nz} x {self.nx}")
        if not (isinstance(self.max_neighbours, (int, np.integer)) and not isinstance(self.max_neighbours, bool)
                and self.max_neighbours >= 1):
            raise InvalidValueError(f"collision grid's max_neighbours must be an integer >= 1, got "
                                    f"{self.max_neighbours!r}")
        if not self.tile >= 4.0:
            raise InvalidValueError(f"collision tiles must be at least 4 m (agents interact over ~2 m), got {self.tile}")
        self.sidestep = np.asarray(self.sidestep, np.float64).reshape(-1)
        self.angles = np.asarray(self.angles, np.float64).reshape(-1)
        self.sides = np.asarray(self.sides, np.float64).reshape(-1)
        if self.angles.size == 0 or self.angles[0] != 0.0 or not (np.abs(self.angles) <= np.pi).all():
            raise InvalidValueError(f"steering angles must start with 0 and lie in -pi..pi, got {self.angles}")
        cells = self.nz * self.nx
        if cells > np.iinfo(INDEX).max:  # refused before anything is allocated
            raise InvalidValueError(f"a collision grid of {cells:,} cells is too large (at most 2^31 - 1): take a "
                                    f"larger cell")
        self.keys = np.empty(0, INDEX)
        self.order = np.empty(0, INDEX)
        self.done = np.empty(0, np.uint8)
        self.starts = np.zeros(cells + 1, INDEX)
        self._layout(self.tile)

    def _layout(self, tile: float) -> None:
        """Tiles of ``cpt`` cells a side, ``ntz`` rows of ``ntx``."""
        cpt = max(1, math.ceil(tile / self.cell))
        self.cpt, self.tile = cpt, cpt * self.cell
        self.ntz, self.ntx = math.ceil(self.nz / cpt), math.ceil(self.nx / cpt)

    def fit(self, capacity: int, reach: float) -> None:
        """Scratch for ``capacity`` rows; tiles wider than ``reach`` (the farthest one agent looks)."""
        if self.order.size < capacity:
            if capacity > np.iinfo(INDEX).max:
                raise InvalidValueError(f"a collision grid holds at most 2^31 - 1 rows, asked for {capacity:,}")
            self.keys = np.empty(capacity, INDEX)
            self.order = np.empty(capacity, INDEX)
            self.done = np.empty(capacity, np.uint8)
        if not reach < self.tile:
            self._layout(math.ceil(reach) + 1.0)

    def cells(self, n: int) -> CellList:
        """The cell list of the first ``n`` rows as the kernels take it (after :meth:`fit` for n rows)."""
        return CellList(self.order[:n], self.starts, float(self.x0), float(self.z0), 1.0 / self.cell, self.nz,
                        self.nx)

    @property
    def tiling(self) -> Tiling:
        """The step resolution's tiles."""
        return Tiling(self.cpt, self.ntz, self.ntx)

    @classmethod
    def covering(cls, hm: Heightmap, cell: float, **options) -> CollisionGrid:
        """A grid over the heightmap's area."""
        if not positive_length(cell):  # before dividing by it
            raise InvalidValueError(f"collision grid needs cell > 0 and a positive size, got cell {cell!r}")
        nz, nx = hm.shape
        return cls(hm.x0, hm.z0, cell, max(1, math.ceil(nz * hm.cell / cell)),
                   max(1, math.ceil(nx * hm.cell / cell)), **options)


class InterCollision(System):
    """Steer planned steps around neighbours, then keep only steps that overlap nobody and no wall.

    ``parts``: ms of the last run's cell list sort (``register``), steering (``steer``) and step resolution
    (``resolve``, with the scan for the longest step and the rare widening of the tiles).
    """

    phase = Phase.SIMULATE
    after = (HeightmapAvoidance,)
    reads = ("position", "step", "radius", "velocity", optional("goal"))
    writes = ("step", "steering")
    needs = (Walls, NavigationSettings)
    needs_mut = (CollisionGrid,)

    _no_field = GoalField(np.zeros(0, np.int32), np.zeros((0, 1, 1), np.float32), 0.0, 0.0, 1.0)

    def run_if(self) -> bool:
        return self.world.agents.count > 0

    def _field(self) -> GoalField:
        """Goals and walking distances the steering scores directions by (none without goals)."""
        if not (self.world.has(FlowField) and "goal" in self.world.agents):
            return self._no_field
        field = self.world.resource(FlowField)
        return GoalField(self.world.agents["goal"], field.distance, float(field.x0), float(field.z0),
                         1.0 / field.cell)

    def _rules(self, s: NavigationSettings, grid: CollisionGrid, wall_sight: float, dt: float) -> SteerRules:
        """The steering's parameters for this step."""
        return SteerRules(float(s.sight), float(s.headway), float(s.repulsion), float(s.passing),
                          float(s.look_behind), float(wall_sight), int(grid.max_neighbours), float(grid.free_time),
                          int(s.resteer), int(self.world.frame), float(s.speed_up(dt)), float(s.keep_right))

    def run(self, dt: float) -> None:
        agents, grid = self.world.agents, self.world.resource(CollisionGrid)
        walls, s = self.world.resource(Walls), self.world.resource(NavigationSettings)
        dt = s.clamp_dt(dt)
        position, step, radius = agents["position"], agents["step"], agents["radius"]
        n = agents.count
        r_max = float(radius.max())
        grid.fit(agents.capacity, 0.0)
        cells, keys, done = grid.cells(n), grid.keys[:n], grid.done[:n]
        clock = [time.perf_counter()]
        register(position, cells, keys)
        clock.append(time.perf_counter())
        if dt > 0.0:
            rules = self._rules(s, grid, max(walls.reach - r_max, 0.0), dt)
            steer(position, agents["velocity"], step, radius, r_max, cells, walls.grid, self._field(), rules,
                  grid.angles, grid.sides, agents["steering"], agents.ids, dt)
        clock.append(time.perf_counter())
        reach = 2.0 * r_max + 2.0 * longest(step, XZ) + 1e-3
        if not reach < grid.tile:
            grid.fit(agents.capacity, reach)  # wider tiles; the cell list is the same
        bands = tile_bands(cells.starts, grid.nz, grid.nx, grid.cpt, grid.ntz, nb.get_num_threads())
        grid.cancelled = resolve(position, step, radius, done, cells, grid.tiling, bands, reach, walls.grid,
                                 grid.sidestep, self.world.frame % 2 == 1)
        clock.append(time.perf_counter())
        self.parts = {name: (b - a) * 1e3 for name, a, b in zip(("register", "steer", "resolve"), clock, clock[1:])}
