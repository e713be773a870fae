"""Goals: agents walk towards destinations along flow fields and pick new ones on arrival.

A :class:`FlowField` holds, for each of k goal positions, the walking
distance from every walkable cell (Dijkstra, 8-connected, no corner
cutting; optionally weighted up near walls) and the heading towards the lowest neighbour. Each step the
:class:`Goals` system turns every agent's ``bearing`` (the way it means to
walk; its body's ``heading`` follows the way it does walk,
:mod:`systems.facing`) towards its field's heading (at most
``turn_rate * dt``), and gives agents that come within their own
arrival distance of their goal (``arrival`` plus up to ``arrival_spread``,
fixed per agent and goal, so arrivals spread over a disc instead of
meeting on one point) another goal: drawn from the world's generator, or
with ``route="cycle"`` the next one (a patrol of the goals in order).
An agent held below ``slow`` of its speed for ``patience`` seconds
(a jam in its way) gives up its goal and walks for another: with
``route="random"`` the goal whose heading where it stands is nearest the
way it is drifting (:func:`with_the_flow`: it joins the stream it is
caught in instead of turning against it), with ``"cycle"`` the next one.
Jams shed their edges instead of growing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from engine.city.heightmap import Heightmap
from engine.city.walls import Walls
from engine.errors import InvalidValueError
from engine.system import Phase, System
from systems.goals.kernels import (GAVE_UP, MAX_COST_RATIO, NO_MOVE, WAY_HEADINGS, GoalRules, HeadingField,
                                   advance_fields, bucket_count, bucket_width, cost_bounds, field_work, flow_fields,
                                   open_moves, start_buckets, steer, weighted_cost)
from systems.navigation_settings import NavigationSettings


@dataclass
class FlowField:
    """Per-goal distance (k, nz, nx) and heading (k, nz, nx) fields on a grid of ``cell`` metres.

    A field built by :func:`build_flow_field` keeps what it was computed
    from (``walkable``, the static ``cost`` per metre, the ``blocked``
    moves, each goal's cell) so :meth:`recompute` can redo goals with an
    extra cost (the crowd's congestion, :mod:`systems.congestion`); a field
    given outright (:meth:`given`: the ring scenario's tangent) has none and
    stays as it is.

    The headings are held as each cell's ``way``, an index into the
    ``headings`` the field can hold: a built field points each cell along
    one of the 8 moves to a lower neighbour (``WAY_HEADINGS``: those 8 and
    NaN, no lower neighbour), so one byte a cell says it, a quarter of a
    float32's memory; a field given outright holds its distinct headings
    (:meth:`given`). The Goals system reads every agent's cell on every step,
    the whole field at city size, which as float32 (46 MB for 8 goals on a
    2.4 km city) came from memory each step. :attr:`heading` and
    :meth:`heading_at` give the headings as float32, rad.
    """

    goals_xz: np.ndarray  # (k, 2) float64, local
    distance: np.ndarray  # (k, nz, nx) float32, m; inf where unreachable
    way: np.ndarray  # (k, nz, nx) uint8 (a built field; given: the narrowest unsigned type), into ``headings``
    headings: np.ndarray  # (m,) float32, rad; NaN: head straight for the goal (at goals and where unreachable)
    x0: float
    z0: float
    cell: float
    walkable: np.ndarray | None = None  # (nz, nx) bool, on the field's grid
    cost: np.ndarray | None = None  # (nz, nx) float32 >= 1, the static cost per metre
    blocked: np.ndarray | None = None  # (nz, nx) uint8, moves refused (walls between centres)
    cells: np.ndarray | None = None  # (k, 2) int64, each goal's (row, column)

    def __post_init__(self) -> None:
        way, headings = np.asarray(self.way), np.asarray(self.headings)
        if way.dtype.kind != "u" or headings.dtype != np.float32 or headings.ndim != 1:
            raise InvalidValueError(f"a flow field's ways must be unsigned integers into float32 headings (m,), got "
                                    f"{way.dtype} into {headings.dtype} {headings.shape}")
        if np.ndim(self.distance) != 3 or np.shape(self.distance) != way.shape or len(way) != self.count:
            raise InvalidValueError(f"a flow field's distances and ways must be (goals, nz, nx) for its "
                                    f"{self.count} goals, got {np.shape(self.distance)} and {way.shape}")

    @classmethod
    def given(cls, goals_xz: np.ndarray, distance: np.ndarray, heading: np.ndarray, x0: float, z0: float,
              cell: float) -> FlowField:
        """A field given outright: distances and headings (k, nz, nx) float32 (rad; NaN: head straight for the
        goal), kept as they are (each distinct heading once, each cell's way the index of its own: the same
        float32s back)."""
        distance, heading = np.asarray(distance, np.float32), np.asarray(heading, np.float32)
        if heading.shape != distance.shape or heading.ndim != 3 or len(heading) != len(goals_xz):
            raise InvalidValueError(f"a flow field given outright needs distances and headings of (goals, nz, nx) "
                                    f"for {len(goals_xz)} goals, got {distance.shape} and {heading.shape}")
        headings, way = np.unique(heading, return_inverse=True)  # NaNs collapse into one (sorted last)
        way = way.reshape(heading.shape).astype(np.min_scalar_type(max(len(headings) - 1, 0)))
        return cls(np.asarray(goals_xz, np.float64), distance, way, headings.astype(np.float32), x0, z0, cell)

    @property
    def count(self) -> int:
        return len(self.goals_xz)

    @property
    def heading(self) -> np.ndarray:
        """The headings (k, nz, nx) float32, rad (NaN: head straight for the goal), made from ``way``: a new
        read-only array (write ``way``, not this)."""
        out = self.heading_at(slice(None), slice(None), slice(None))
        out.flags.writeable = False
        return out

    def heading_at(self, goal, i, j) -> np.ndarray:
        """``heading[goal, i, j]`` (numpy indices) without making the whole field: float32, rad; NaN where the
        way is past ``headings`` (as the kernel reads it)."""
        way = np.asarray(self.way[goal, i, j])
        known = way < len(self.headings)
        return np.where(known, self.headings[np.where(known, way, 0)], np.float32(np.nan)).astype(np.float32)

    @property
    def recomputable(self) -> bool:
        return self.walkable is not None

    def recompute(self, goals: np.ndarray, factor: np.ndarray | None = None) -> None:
        """Redo the fields of ``goals`` with the cost per metre times ``factor`` (nz, nx) (>= 1; None: the static
        cost alone), in place."""
        goals, cost, _, _ = self.checked(goals, factor)
        flow_fields(self.walkable, cost, self.blocked, self.cells, goals, self.cell, self.distance, self.way)

    def checked(self, goals: np.ndarray, factor: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, float, float]:
        """:meth:`recompute`'s input checked (:class:`InvalidValueError` naming the fault): the goals (m,) int64,
        the cost per metre (nz, nx) float32 to compute them with, and its cheapest and dearest walkable cell."""
        if not self.recomputable:
            raise InvalidValueError("this flow field was given outright and keeps no grid to recompute from")
        if self.walkable.size >= 2 ** 31:
            raise InvalidValueError(f"a flow field of {self.walkable.size:,} cells: 2**31 or more")
        nz, nx = self.walkable.shape
        grids = (np.shape(self.cost), np.shape(self.blocked), np.shape(self.distance), np.shape(self.way))
        if grids != ((nz, nx), (nz, nx), (self.count, nz, nx), (self.count, nz, nx)):  # the kernels index them so
            raise InvalidValueError(f"a flow field's cost, blocked moves, distances and ways must be {nz} x {nx} "
                                    f"like its walkable mask (the last two for each of {self.count} goals), got "
                                    f"{grids}")
        if self.way.dtype != np.uint8 or not np.array_equal(self.headings, WAY_HEADINGS, equal_nan=True):
            raise InvalidValueError(f"a recomputed flow field holds its ways as uint8 into WAY_HEADINGS (the 8 moves "
                                    f"and NaN), got {self.way.dtype} into {len(self.headings)} headings")
        cells = np.asarray(self.cells)
        if cells.shape != (self.count, 2) or not ((cells >= 0) & (cells < (nz, nx))).all():
            raise InvalidValueError(f"a flow field's goal cells must be {self.count} (row, column) pairs on its "
                                    f"{nz} x {nx} grid")  # the kernels index the grid with them
        goals = np.asarray(goals, np.int64).reshape(-1)
        if goals.size and (goals.min() < 0 or goals.max() >= self.count):
            raise InvalidValueError(f"goals {goals.tolist()} outside 0..{self.count - 1}")
        cost = np.ascontiguousarray(self.cost, np.float32)
        if factor is None:
            lo, hi, ok = cost_bounds(self.walkable, cost)
        else:
            factor = np.asarray(factor)
            if factor.shape != cost.shape or factor.dtype.kind not in "fiu":
                raise InvalidValueError(f"a cost factor must be {cost.shape} numbers, got {factor.shape} "
                                        f"{factor.dtype}")
            cost, static = np.empty_like(cost), cost
            lo, hi, ok, raised = weighted_cost(self.walkable, static, factor, cost)
            if not raised:  # NaN fails too
                raise InvalidValueError("a cost factor must be >= 1 everywhere")
        if not ok:
            raise InvalidValueError("a flow field's cost per metre must be positive and finite on every walkable cell")
        if hi > MAX_COST_RATIO * lo:
            raise InvalidValueError(f"a flow field's costs span {lo:g}..{hi:g}: more than {MAX_COST_RATIO:g} times "
                                    f"apart (a congestion weight too large?)")
        return goals, cost, lo, hi

    def distance_at(self, goal: np.ndarray, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Walking distance (n,) float32 of points to their goals; inf outside the map or unreachable."""
        nz, nx = self.distance.shape[1:]
        i = np.floor((np.asarray(z, np.float64) - self.z0) / self.cell).astype(np.int64)
        j = np.floor((np.asarray(x, np.float64) - self.x0) / self.cell).astype(np.int64)
        inside = (i >= 0) & (i < nz) & (j >= 0) & (j < nx)
        out = np.full(len(i), np.inf, np.float32)
        out[inside] = self.distance[np.asarray(goal)[inside], i[inside], j[inside]]
        return out


class FieldBatch:
    """:meth:`FlowField.recompute` of some goals spread over calls: :meth:`advance` goes on with every goal's
    field (one a thread) by a budget of work, :meth:`publish` writes them into the field at once when all are
    done, so the steps between never see a field half made. The fields are :meth:`FlowField.recompute`'s bit
    for bit, whatever the budgets (:func:`systems.goals.kernels.advance_fields`).
    """

    def __init__(self, field: FlowField, goals: np.ndarray, factor: np.ndarray | None = None,
                 reuse: FieldBatch | None = None) -> None:
        """``reuse``: a finished batch of as many goals of this field, whose scratch arrays this one takes over
        (fresh memory costs its first touch)."""
        goals, cost, lo, hi = field.checked(goals, factor)
        nz, nx = field.walkable.shape
        n, m = nz * nx, len(goals)
        self.field, self.goals, self.cost = field, goals, cost
        self.width = bucket_width(field.cell, lo) if m else 1.0
        if reuse is not None and reuse.field is field and len(reuse.goals) == m and reuse.done:
            self.moves, self.dist, self.nxt, self.prv = reuse.moves, reuse.dist, reuse.nxt, reuse.prv
            self.distance, self.way = reuse.distance, reuse.way
        else:
            self.moves = np.empty((nz, nx), np.uint8)
            open_moves(field.walkable, field.blocked, self.moves)
            self.dist, self.nxt, self.prv = np.empty((m, n)), np.empty((m, n), np.int32), np.empty((m, n), np.int32)
            self.distance = np.empty((m, nz, nx), np.float32)
            self.way = np.empty((m, nz, nx), np.uint8)
        self.head = np.empty((m, bucket_count(field.cell, lo, hi) if m else 1), np.int32)
        self.state = np.zeros((m, 3), np.int64)
        for t, g in enumerate(goals):
            i, j = field.cells[g]
            if field.walkable[i, j]:
                start_buckets(i * nx + j, self.dist[t], self.head[t], self.nxt[t], self.prv[t], self.state[t])
            else:  # nothing to settle: all inf, all NO_MOVE, as recompute leaves it
                self.dist[t] = np.inf
        self.work = self.work_of(field)
        self._left = m

    @staticmethod
    def work_of(field: FlowField) -> int:
        """A field's whole work on ``field``'s grid, in :meth:`advance`'s units (an upper bound)."""
        nz, nx = field.walkable.shape
        return int(field_work(nz, nx, int(field.walkable.sum())))

    @property
    def done(self) -> bool:
        return self._left == 0

    def advance(self, budget: int) -> bool:
        """Go on with each field by at most ``budget`` units (>= 0; a field's whole is :attr:`work`); True once
        all are done."""
        if self._left and budget > 0:
            self._left = advance_fields(self.moves, self.cost, self.field.cell, self.width, self.dist, self.head,
                                        self.nxt, self.prv, self.state, self.distance, self.way, int(budget))
        return self.done

    def publish(self) -> None:
        """Write the finished fields into the field (:class:`InvalidValueError` before they are)."""
        if not self.done:
            raise InvalidValueError("a field batch is published only when done")
        self.field.distance[self.goals] = self.distance
        self.field.way[self.goals] = self.way


def coarse_walkable(walkable: np.ndarray, factor: int) -> np.ndarray:
    """Walkable mask pooled by ``factor``: a coarse cell is walkable if any fine cell is."""
    if factor == 1:
        return walkable
    nz, nx = walkable.shape
    cz, cx = -(-nz // factor), -(-nx // factor)
    padded = np.zeros((cz * factor, cx * factor), bool)
    padded[:nz, :nx] = walkable
    return padded.reshape(cz, factor, cx, factor).any(axis=(1, 3))


def build_flow_field(hm: Heightmap, walkable: np.ndarray, goals_xz: np.ndarray, factor: int = 1,
                     walls: Walls | None = None, keep: float = 1.0, wall_cost: float = 0.0) -> FlowField:
    """Flow fields for goal positions (k, 2) on the heightmap grid pooled by ``factor``.

    With ``walls``, no move crosses a wall (however thin: the heightmap may
    miss a 10 cm wall between cell centres), and a cell whose centre is
    ``c < keep`` m from a wall costs ``1 + wall_cost (1 - c / keep)`` per
    metre, so paths keep off walls where the street is wide enough and
    still pass narrow openings.
    """
    goals_xz = np.asarray(goals_xz, np.float64).reshape(-1, 2)
    if not (math.isfinite(wall_cost) and wall_cost >= 0.0 and math.isfinite(keep) and keep > 0.0):
        raise InvalidValueError(f"a flow field's wall cost must be >= 0 and its keep distance > 0 m, got "
                                f"{wall_cost!r} and {keep!r}")
    if len(goals_xz) == 0 or not np.isfinite(goals_xz).all():
        raise InvalidValueError("a flow field needs at least one finite goal position")
    mask = coarse_walkable(walkable, factor)
    cell = hm.cell * factor
    nz, nx = mask.shape
    cost = np.ones((nz, nx), np.float32)
    blocked = np.zeros((nz, nx), np.uint8) if walls is None else walls.moves(hm.x0, hm.z0, cell, (nz, nx))
    if walls is not None and wall_cost > 0:
        cz, cx = np.meshgrid(hm.z0 + (np.arange(nz) + 0.5) * cell, hm.x0 + (np.arange(nx) + 0.5) * cell,
                             indexing="ij")
        near = walls.distance(cx.ravel(), cz.ravel()).reshape(nz, nx)
        cost += (wall_cost * np.clip(1.0 - near / keep, 0.0, 1.0)).astype(np.float32)
    cells = np.empty((len(goals_xz), 2), np.int64)
    for g, (gx, gz) in enumerate(goals_xz):
        i, j = int((gz - hm.z0) // cell), int((gx - hm.x0) // cell)
        if not (0 <= i < nz and 0 <= j < nx and mask[i, j]):
            raise InvalidValueError(f"goal {g} at ({gx:.2f}, {gz:.2f}) is not on a walkable cell")
        cells[g] = i, j
    distance = np.empty((len(goals_xz), nz, nx), np.float32)
    field = FlowField(goals_xz, distance, np.full(distance.shape, NO_MOVE, np.uint8), WAY_HEADINGS.copy(), hm.x0,
                      hm.z0, cell, mask, cost, blocked, cells)
    field.recompute(np.arange(len(goals_xz)))
    return field


class Goals(System):
    """Steer agents along their goal's flow field; new goals on arrival."""

    phase = Phase.SIMULATE
    reads = ("position", "bearing", "goal", "velocity", "speed", "waited")
    writes = ("bearing", "goal", "waited")
    needs = (FlowField, NavigationSettings)

    def setup(self, world) -> None:
        self._arrived = np.zeros(0, np.uint8)

    def run_if(self) -> bool:
        return self.world.agents.count > 0

    def run(self, dt: float) -> None:
        agents, field = self.world.agents, self.world.resource(FlowField)
        settings = self.world.resource(NavigationSettings)
        if self._arrived.size < agents.count:
            self._arrived = np.zeros(agents.capacity, np.uint8)
        arrived = self._arrived[: agents.count]
        max_turn = settings.turn_rate * settings.clamp_dt(dt)
        headings = HeadingField(field.way, field.headings, float(field.x0), float(field.z0), 1.0 / field.cell)
        rules = GoalRules(float(settings.arrival), float(settings.arrival_spread), float(max_turn),
                          float(settings.clamp_dt(dt)), float(settings.patience), float(settings.slow))
        bad = steer(agents["position"], agents["bearing"], agents["goal"], agents.ids, field.goals_xz, headings, rules,
                    arrived, agents["velocity"], agents["speed"], agents["waited"])
        if bad:
            goal = agents["goal"]
            rows = np.flatnonzero((goal < 0) | (goal >= field.count))
            raise InvalidValueError(f"agents {agents.ids_of(rows[:5]).tolist()} have goals "
                                    f"{goal[rows[:5]].tolist()} outside 0..{field.count - 1} ({len(rows)} in all)")
        rows = np.flatnonzero(arrived)
        if rows.size and field.count > 1:
            goal = agents["goal"]
            skip = 0 if settings.route == "cycle" else self.world.rng.integers(0, field.count - 1, rows.size)
            new = (goal[rows] + 1 + skip) % field.count
            if settings.route == "random":
                gave_up = arrived[rows] == GAVE_UP
                held = rows[gave_up]
                x, z = agents["position"][held][:, [0, 2]].astype(np.float64).T
                new[gave_up] = with_the_flow(field, x, z, agents["velocity"][held], goal[held], new[gave_up])
            goal[rows] = new


MIN_DRIFT = 0.05  # m/s: a held-up agent drifting slower than this has no direction to keep


def with_the_flow(field: FlowField, x: np.ndarray, z: np.ndarray, velocity: np.ndarray, current: np.ndarray,
                  fallback: np.ndarray) -> np.ndarray:
    """The goal (other than ``current``) whose field heading at (x, z) is nearest the way each agent drifts.

    A held-up agent that gives up its goal takes one it can walk towards by
    going the way the crowd lets it (its smoothed ``velocity`` (m, 2)): it
    joins the stream it is caught in instead of turning against it. Agents
    drifting slower than ``MIN_DRIFT``, off the field, or with no other
    reachable goal keep ``fallback``.
    """
    nz, nx = field.way.shape[1:]
    fi, fj = (z - field.z0) / field.cell, (x - field.x0) / field.cell
    on = (fi >= 0) & (fj >= 0) & (fi < nz) & (fj < nx)  # False for NaN
    i, j = np.where(on, fi, 0).astype(np.int64), np.where(on, fj, 0).astype(np.int64)
    vx, vz = velocity[:, 0].astype(np.float64), velocity[:, 1].astype(np.float64)
    h = field.heading_at(slice(None), i, j).astype(np.float64)  # (k, m)
    score = np.sin(h) * vx + np.cos(h) * vz
    score[~np.isfinite(score)] = -np.inf
    score[current, np.arange(len(x))] = -np.inf
    best = np.argmax(score, axis=0) if len(x) else np.zeros(0, np.int64)
    use = on & (np.hypot(vx, vz) > MIN_DRIFT) & np.isfinite(score.max(axis=0, initial=-np.inf))
    return np.where(use, best, fallback).astype(fallback.dtype)
