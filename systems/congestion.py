"""Congestion: routes that go round crowds, after Treuille, Cooper and Popovic's continuum crowds (2006).

With one static flow field per goal, everyone bound for a goal takes the
same shortest streets: where two such streams cross, a knot forms and
keeps being fed, and over minutes the knots grow into jams. Here each
goal's field is recomputed in turn (all of them once every
``NavigationSettings.reroute`` s, ``reroute_batch`` at a time, in
parallel, so no frame pays for all and any thread count gives the same
crowd; with ``rerouting="spread"`` each batch's work is spread over the
steps until the next, :class:`Rerouting`) with the cost of a metre raised by
how much the crowd there slows walking: the local density rho (agents
per walkable m^2 over a square about ``WINDOW`` m a side) gives
Weidmann's walking speed ``v(rho) = v0 (1 - exp(-gamma (1/rho -
1/rho_max)))`` (v0 cancels), and a cell costs ``1 + congestion (v0 /
v(rho) - 1)`` times its static cost, v0 / v(rho) at most
``MAX_SLOWDOWN`` (a standing crowd stays passable, at a price). The
Goals system steers along the new headings and the inter-collision
steering scores directions by the new distances, so people bound for a
goal spread over parallel streets and go round a knot instead of into
it. ``congestion`` 0 (or a field given outright, such as
the ring scenario's tangent) keeps the static shortest paths.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from engine.errors import InvalidValueError
from engine.system import Phase, System
from systems.goals import FieldBatch, FlowField, Goals
from systems.navigation_settings import NavigationSettings

GAMMA, RHO_MAX = 1.913, 5.4  # Weidmann (1993): /m^2
WINDOW = 2.5  # m, about the side of the square the density is averaged over (:func:`window_half`)
MAX_SLOWDOWN = 20.0  # the largest v0 / v(rho) counted (at and past rho_max v is 0)
SPREAD_MARGIN = 1.25  # a spread batch's budget over its share of the time: its work is an upper bound, this too
ALL_WORK = 2 ** 62  # a budget that finishes any batch (and any factor pass)


def weidmann_speed(rho: np.ndarray, v0: float = 1.34) -> np.ndarray:
    """Weidmann's walking speed (m/s) at density ``rho`` (/m^2); v0 at rho 0, 0 at rho_max and above."""
    rho = np.asarray(rho, np.float64)
    with np.errstate(divide="ignore"):
        inv = np.where(rho > 0.0, 1.0 / np.maximum(rho, 1e-300), np.inf)
    return v0 * np.clip(1.0 - np.exp(-GAMMA * (inv - 1.0 / RHO_MAX)), 0.0, 1.0)


@nb.njit(cache=True)
def crowd_counts(position, x0, z0, inv, out):
    """Agents per cell of the grid ``out`` (nz, nx) float32 (zeroed first) of 1 / ``inv`` m from (x0, z0);
    positions off the grid or not finite are not counted."""
    out[:, :] = 0.0
    nz, nx = out.shape
    for r in range(position.shape[0]):
        fi = (np.float64(position[r, 2]) - z0) * inv
        fj = (np.float64(position[r, 0]) - x0) * inv
        if fi >= 0.0 and fj >= 0.0 and fi < nz and fj < nx:  # False for NaN; floats first: int() of 1e19 overflows
            out[int(fi), int(fj)] += 1.0


@nb.njit(cache=True, parallel=True)
def _box_sums(values, half, out):
    """:func:`box_sum` of ``values`` (nz, nx) float64 into ``out``: running sums down the columns (blocks of
    columns in parallel), differenced, then along each row, in float64 and in the order ``np.cumsum`` adds."""
    nz, nx = values.shape
    run = np.empty((nz + 1, nx))
    for block in nb.prange((nx + 255) // 256):
        j0, j1 = block * 256, min(nx, block * 256 + 256)
        run[0, j0:j1] = 0.0
        for i in range(nz):
            for j in range(j0, j1):
                run[i + 1, j] = run[i, j] + values[i, j]
        for i in range(nz):
            hi, lo = min(i + half + 1, nz), max(i - half, 0)
            for j in range(j0, j1):
                out[i, j] = run[hi, j] - run[lo, j]
    for i in nb.prange(nz):
        row = np.empty(nx + 1)
        row[0] = 0.0
        for j in range(nx):
            row[j + 1] = row[j] + out[i, j]
        for j in range(nx):
            out[i, j] = row[min(j + half + 1, nx)] - row[max(j - half, 0)]


def box_sum(values: np.ndarray, half: int) -> np.ndarray:
    """Sum of ``values`` (nz, nx) over the (2 half + 1)^2 cells around each cell (clipped at the edges), float64."""
    values = np.ascontiguousarray(values, np.float64)
    if values.ndim != 2 or half < 0:
        raise InvalidValueError(f"box_sum needs a 2-D array and half >= 0, got {values.shape} and {half}")
    out = np.empty(values.shape)
    if values.size:
        _box_sums(values, int(half), out)
    return out


def window_half(cell: float) -> int:
    """h: the density window is the (2 h + 1)^2 cells around a cell, the odd count nearest ``WINDOW`` m a side."""
    return max(0, round(0.5 * (WINDOW / cell - 1.0)))


def walkable_area(field: FlowField) -> np.ndarray:
    """Walkable m^2 (nz, nx) in each cell's density window (:func:`window_half`): what :func:`crowd_density`
    divides by, the same while the field's grid is (:class:`Congestion` keeps it)."""
    return box_sum(field.walkable, window_half(field.cell)) * field.cell ** 2


def _counted(position: np.ndarray, field: FlowField, out: np.ndarray) -> np.ndarray:
    """:func:`crowd_counts` of positions (n, 3) on ``field``'s grid into ``out``, the shape checked first (the
    kernel reads column 2 of every row)."""
    position = np.asarray(position)
    if position.ndim != 2 or position.shape[1] != 3:
        raise InvalidValueError(f"crowd positions must be (n, 3) x, y, z, got {position.shape}")
    crowd_counts(position, field.x0, field.z0, 1.0 / field.cell, out)
    return out


def crowd_density(position: np.ndarray, field: FlowField, area: np.ndarray | None = None) -> np.ndarray:
    """Agents per walkable m^2 (nz, nx) around each cell of ``field``'s grid (:func:`window_half`); ``area``:
    :func:`walkable_area` of the field, when kept."""
    counts = _counted(position, field, np.empty(field.walkable.shape, np.float32))
    area = walkable_area(field) if area is None else area
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(area > 0.0, box_sum(counts, window_half(field.cell)) / np.maximum(area, 1e-300), 0.0)


@nb.njit(cache=True, inline="always")
def _factor_of(count, area, congestion):
    """The cost factor of a cell whose density window holds ``count`` agents on ``area`` walkable m^2: the
    operations of :func:`crowd_density`, :func:`weidmann_speed` (v0 1) and :func:`congestion_factor`'s cap, one
    by one (an empty or wall-only window: 1, as those give it)."""
    if not (count > 0.0 and area > 0.0):
        return np.float32(1.0)
    rho = count / max(area, 1e-300)
    speed = min(max(1.0 - math.exp(-GAMMA * (1.0 / max(rho, 1e-300) - 1.0 / RHO_MAX)), 0.0), 1.0)
    slowdown = min(1.0 / max(speed, 1.0 / MAX_SLOWDOWN), MAX_SLOWDOWN)
    return np.float32(1.0 + congestion * (slowdown - 1.0))


@nb.njit(cache=True)
def factor_table(cells, square, congestion):
    """:func:`_factor_of` (top + 1, ``cells`` + 1) float32 for every whole count of agents 0..top (rows) and
    every count of walkable cells 0..``cells`` (columns) of a density window, its area that count times
    ``square`` m^2 (the product :func:`walkable_area` takes). Row top is past rho_max on any window, the cap:
    so is every count beyond it."""
    top = int(math.ceil(RHO_MAX * cells * square)) + 1
    table = np.empty((top + 1, cells + 1), np.float32)
    for c in range(top + 1):
        for w in range(cells + 1):
            table[c, w] = _factor_of(np.float64(c), w * square, congestion)
    return table


FACTOR_ROWS = 32  # the rows of the grid one thread's share of :func:`_factors` runs down at a time


@nb.njit(cache=True, parallel=True)
def _factors(counts, area, half, square, table, out, r0, r1):
    """:func:`congestion_factor` of agents per cell ``counts`` (nz, nx) float32 into rows ``r0``..``r1`` of ``out``
    (nz, nx) float32, read from its :func:`factor_table` (``area`` :func:`walkable_area`'s, whole cells of
    ``square`` m^2); ``r0`` a multiple of ``FACTOR_ROWS``.

    Each block of ``FACTOR_ROWS`` rows (in parallel) keeps the column sums of its current row's window (a row
    added and a row taken away as it goes down) and differences their running sum along the row: the counts
    are whole numbers, so every sum is exact in float64 and equals :func:`box_sum`'s whatever the order.
    """
    nz, nx = counts.shape
    top, cells = table.shape[0] - 1, table.shape[1] - 1
    b0 = r0 // FACTOR_ROWS
    for block in nb.prange(b0, (r1 + FACTOR_ROWS - 1) // FACTOR_ROWS):
        i0, i1 = block * FACTOR_ROWS, min(r1, block * FACTOR_ROWS + FACTOR_ROWS)
        column = np.zeros(nx)
        for i in range(max(i0 - half, 0), min(i0 + half, nz - 1) + 1):
            for j in range(nx):
                column[j] += counts[i, j]
        run = np.empty(nx + 1)
        run[0] = 0.0
        for i in range(i0, i1):
            if i > i0:
                if i + half < nz:
                    for j in range(nx):
                        column[j] += counts[i + half, j]
                if i - half - 1 >= 0:
                    for j in range(nx):
                        column[j] -= counts[i - half - 1, j]
            for j in range(nx):
                run[j + 1] = run[j] + column[j]
            for j in range(nx):
                count = run[min(j + half + 1, nx)] - run[max(j - half, 0)]
                w = area[i, j] / square + 0.5
                w = min(max(w, 0.0), np.float64(cells))  # never off the table: a NaN area reads column 0
                out[i, j] = table[min(int(count), top), int(w) if w == w else 0]


class FactorPass:
    """:func:`congestion_factor` of the crowd at ``position`` as it stands now, its rows made by :meth:`advance`
    over calls: the agents are counted at once (one pass over the crowd), the factor (one pass over the grid) by
    a budget of cells, so a spread batch's first step does not pay for the whole grid. ``factor`` is the whole
    factor once :attr:`done`."""

    def __init__(self, position: np.ndarray, field: FlowField, congestion: float,
                 area: np.ndarray | None = None, reuse: FactorPass | None = None) -> None:
        """``reuse``: a finished pass on a grid of this shape, whose arrays this one takes over (fresh memory
        costs its first touch); its ``factor`` is overwritten."""
        self.field, self.half = field, window_half(field.cell)
        shape = field.walkable.shape
        if reuse is not None and reuse.done and reuse.factor.shape == shape:
            self.counts, self.factor = reuse.counts, reuse.factor
        else:
            self.counts, self.factor = np.empty(shape, np.float32), np.empty(shape, np.float32)
        _counted(position, field, self.counts)
        self.area = walkable_area(field) if area is None else np.ascontiguousarray(area, np.float64)
        if self.area.shape != self.counts.shape:
            raise InvalidValueError(f"congestion_factor: a walkable area of shape {self.area.shape} for a field of "
                                    f"{self.counts.shape}")
        self.square = field.cell ** 2
        self.table = factor_table((2 * self.half + 1) ** 2, self.square, float(congestion))
        self.rows = 0

    @property
    def work(self) -> int:
        """The cells of the grid: the pass's whole, in :meth:`advance`'s units."""
        return self.factor.size

    @property
    def done(self) -> bool:
        return self.rows >= self.factor.shape[0]

    def advance(self, budget: int) -> int:
        """Make the next rows, about ``budget`` cells of them in whole blocks of ``FACTOR_ROWS`` (none for a
        budget of 0); returns the cells made."""
        nz, nx = self.factor.shape
        if self.done or budget <= 0:
            return 0
        blocks = -(-int(budget) // max(nx * FACTOR_ROWS, 1))
        r0, r1 = self.rows, min(nz, self.rows + blocks * FACTOR_ROWS)
        if nx:
            _factors(self.counts, self.area, self.half, self.square, self.table, self.factor, r0, r1)
        self.rows = nz if nx == 0 else r1
        return (r1 - r0) * nx


def congestion_factor(position: np.ndarray, field: FlowField, congestion: float,
                      area: np.ndarray | None = None) -> np.ndarray:
    """The factor (nz, nx) float32 >= 1 on each cell's cost: ``1 + congestion (v0 / v(rho) - 1)``, capped, with
    rho :func:`crowd_density`'s (``area``: :func:`walkable_area` of the field, when kept).

    A window holds a whole number of agents on a whole number of walkable cells, so the factor is read from a
    small :func:`factor_table` in one pass over the grid (:func:`_factors`, by :class:`FactorPass`). The
    table's exponential is the C library's: a cell may differ from numpy's composition of those functions in
    the last bit (a test holds the two together).
    """
    factor = FactorPass(position, field, congestion, area)
    factor.advance(ALL_WORK)
    return factor.factor


class RerouteSchedule:
    """Which goals to recompute this step: round robin, all ``count`` once per ``period`` s, ``batch`` at a time
    (the fields of a batch are computed in parallel, one per thread)."""

    def __init__(self, count: int, period: float, batch: int = 1) -> None:
        self.count, self.period, self.batch = count, period, max(1, min(batch, count))
        self._credit, self._next = 0.0, 0

    def due(self, dt: float) -> np.ndarray:
        self._credit = min(self._credit + max(dt, 0.0) * self.count / self.period, float(self.count))
        m = int(math.floor(self._credit + 1e-9))  # 120 steps of 1/30 s make a whole 4 s
        m -= m % self.batch if m < self.count else 0
        self._credit = max(self._credit - m, 0.0)
        goals = (self._next + np.arange(m)) % self.count
        self._next = (self._next + m) % self.count
        return goals


class Rerouting:
    """What :class:`Congestion` keeps between steps and does on each: the schedule, the walkable area of the
    density windows, and with ``rerouting="spread"`` the batch under way (``NavigationSettings.rerouting``): its
    :class:`FactorPass` of the crowd as it stood when the batch was due, then its :class:`FieldBatch`.
    Benchmarks reroute other simulators' crowds with it, on the same terms."""

    def __init__(self) -> None:
        self._schedule: RerouteSchedule | None = None
        self._area: tuple[FlowField, np.ndarray] | None = None  # the field's walkable_area, kept for that field
        self._factor: FactorPass | None = None  # rerouting "spread": the factor of the batch due, being made
        self._factor_done: FactorPass | None = None  # the last one made (its arrays taken over by the next)
        self._goals = np.zeros(0, np.int64)  # the goals of that batch
        self._batch: FieldBatch | None = None  # then its fields under way, or the last batch done
        self._work = 0  # the batch's whole (factor and fields), in the units of their advance

    def step(self, field: FlowField, settings: NavigationSettings, position: np.ndarray, dt: float) -> None:
        """Reroute the goals due after a step of ``dt`` s round the crowd at ``position`` (n, 3) float32."""
        if self._schedule is None or self._schedule.count != field.count:
            self._schedule = RerouteSchedule(field.count, settings.reroute, settings.reroute_batch)
        dt = settings.clamp_dt(dt)
        goals = self._schedule.due(dt)
        if goals.size and (self._area is None or self._area[0] is not field):
            self._area = field, walkable_area(field)
        if settings.rerouting == "at_once":
            if goals.size:
                field.recompute(goals, congestion_factor(position, field, settings.congestion, self._area[1]))
            return
        if self._factor is not None and self._factor.field is not field:  # a new field (a plugin rebuilt it)
            self._factor = None
        if self._batch is not None and self._batch.field is not field:
            self._batch = None
        if self._factor is not None or (self._batch is not None and not self._batch.done):
            self._go_on(ALL_WORK if goals.size else self._budget(settings, field, dt))  # all when the next is due
        if goals.size:
            self._factor = FactorPass(position, field, settings.congestion, self._area[1], reuse=self._factor_done)
            self._goals = goals
            self._work = self._factor.work + FieldBatch.work_of(field)
            self._go_on(self._budget(settings, field, dt))

    def _go_on(self, budget: int) -> None:
        """Spend ``budget`` on the batch under way: its factor first, then its fields; publish them when done."""
        if self._factor is not None:
            budget -= self._factor.advance(budget)
            if not self._factor.done:
                return
            self._batch = FieldBatch(self._factor.field, self._goals, self._factor.factor, reuse=self._batch)
            self._factor, self._factor_done = None, self._factor  # the batch has its cost: the factor is free
            if self._batch.done:  # no goals: nothing to make
                return
        if self._batch is not None and not self._batch.done and budget > 0 and self._batch.advance(budget):
            self._batch.publish()

    def _budget(self, settings: NavigationSettings, field: FlowField, dt: float) -> int:
        """The work a step of ``dt`` s does on a spread batch: its share of the time until the next batch is due
        (``reroute`` s over the goals, a batch of them), a little over so it is done by then; 0 for dt 0."""
        span = settings.reroute * len(self._goals) / field.count
        return 0 if dt <= 0.0 else int(math.ceil(self._work * min(dt / span * SPREAD_MARGIN, 1.0)))


class Congestion(System):
    """Recompute goals' flow fields in turn with the crowd's congestion in their costs (module docstring)."""

    phase = Phase.SIMULATE
    before = (Goals,)
    reads = ("position",)
    needs = (NavigationSettings,)
    needs_mut = (FlowField,)

    def setup(self, world) -> None:
        self._rerouting = Rerouting()

    def run_if(self) -> bool:
        field = self.world.resource(FlowField)
        return self.world.resource(NavigationSettings).congestion > 0 and field.recomputable

    def run(self, dt: float) -> None:
        self._rerouting.step(self.world.resource(FlowField), self.world.resource(NavigationSettings),
                             self.world.agents["position"], dt)
