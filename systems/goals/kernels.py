"""Numba kernels of the goals system: flow fields and steering."""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from engine.city.walls import MOVES, move

TWO_PI = np.float32(2.0 * math.pi)
PI = np.float32(math.pi)
SQRT2 = math.sqrt(2.0)
ARRIVED, GAVE_UP = 1, 2  # the codes :func:`steer` flags agents with


class HeadingField(NamedTuple):
    """The goals' headings as :func:`steer` takes them: ``way`` (k, nz, nx) unsigned integers, each cell's index
    into ``headings`` (m,) float32, rad (NaN, or an index past its end: head straight for the goal), on cells
    of 1 / ``inv`` m from (x0, z0) (:class:`systems.goals.FlowField` says why so)."""

    way: np.ndarray
    headings: np.ndarray
    x0: float
    z0: float
    inv: float


class GoalRules(NamedTuple):
    """:func:`steer`'s parameters: ``arrival`` and ``spread`` (m, :func:`arrival_distance`), ``max_turn`` (rad a
    step), ``dt`` (s), ``patience`` (s) and ``slow`` (the share of an agent's speed below which it is held up)."""

    arrival: float
    spread: float
    max_turn: float
    dt: float
    patience: float
    slow: float


MAX_COST_RATIO = 20_000.0  # the dearest walkable cost over the cheapest that the buckets take (65,536 of them)


@nb.njit(cache=True, inline="always")
def _open_moves(walkable, blocked, i, j):
    """Bit k set where move k from cell (i, j) stays on the grid, lands on a walkable cell, crosses no wall
    (bit k of ``blocked[i, j]``) and, diagonal, needs both orthogonal neighbours walkable (no corner cutting)."""
    nz, nx = walkable.shape
    bits = 0
    for k in range(8):
        di, dj = move(k)
        a, e = i + di, j + dj
        if a < 0 or a >= nz or e < 0 or e >= nx or not walkable[a, e] or (blocked[i, j] >> k) & 1:
            continue
        if di != 0 and dj != 0 and not (walkable[i + di, j] and walkable[i, j + dj]):
            continue
        bits |= 1 << k
    return bits


@nb.njit(cache=True, parallel=True)
def open_moves(walkable, blocked, out):
    """:func:`_open_moves` of every cell into ``out`` (nz, nx) uint8: the moves the flow fields take, the same for
    every goal and cost (rows in parallel)."""
    nz, nx = walkable.shape
    for i in nb.prange(nz):
        for j in range(nx):
            out[i, j] = _open_moves(walkable, blocked, i, j)


@nb.njit(cache=True, inline="always")
def _move_offsets(nx, cell):
    """Each move's step in a flat (row-major) index of rows ``nx`` long, and its length times half a cell's
    metres, the factor on the sum of the two cells' costs (the product in the order the move's cost is taken)."""
    offset = np.empty(8, np.int64)
    half = np.empty(8)
    for k in range(8):
        di, dj = move(k)
        offset[k] = di * nx + dj
        half[k] = (SQRT2 if di != 0 and dj != 0 else 1.0) * cell * 0.5
    return offset, half


@nb.njit(cache=True)
def start_buckets(first, dist, head, nxt, prv, queue):
    """Empty buckets (``head`` all -1), ``dist`` all inf but cell ``first``'s 0, that cell queued in bucket 0:
    ``queue`` int64 [the bucket reached, the cells queued] as :func:`_settle_by_buckets` carries it."""
    dist[:] = np.inf
    head[:] = -1
    dist[first] = 0.0
    nxt[first], prv[first], head[0] = -1, -1, first
    queue[0], queue[1] = 0, 1


@nb.njit(cache=True)
def _settle_by_buckets(moves, cost, nx, cell, dist, width, head, nxt, prv, queue, budget):
    """Dijkstra with Dial's buckets ``width`` m wide (at most half the cheapest move), ``head.size`` of them (a
    power of two, more than the dearest move spans) used round and round, on flat (row-major) arrays: ``moves``
    the cells' :func:`open_moves`, ``cost`` float32, ``dist`` float64 (:func:`start_buckets`); ``nxt`` and
    ``prv`` link a queued cell to its neighbours in its bucket's list. Settles at most ``budget`` cells and
    returns how many; ``queue`` carries where it stopped, so the next call goes on (0 cells queued: done).

    A cell's move lands at least two buckets on (it costs at least twice ``width``), so a settled cell is never
    reached by a shorter way: no cell is marked done, the distance test alone turns those moves away. A
    distance's bucket is floor(distance / ``width``) taken as a product with the reciprocal: rounded, it is
    still monotone in the distance and the same for a queued cell whenever it is asked, which is all the
    buckets need (the distances themselves are the heap's sums whatever the order within a bucket).
    """
    offset, half = _move_offsets(nx, cell)
    per_width, last = 1.0 / width, head.shape[0] - 1
    b, queued, settled = queue[0], queue[1], 0
    while queued > 0:
        slot = b & last
        c = head[slot]
        if c < 0:
            b += 1
            continue
        if settled >= budget:
            break
        settled += 1
        head[slot] = nxt[c]
        if nxt[c] >= 0:
            prv[nxt[c]] = -1
        queued -= 1
        d, here, bits = dist[c], cost[c], moves[c]
        for k in range(8):
            if not (bits >> k) & 1:
                continue
            t = c + offset[k]
            nd = d + half[k] * (here + cost[t])  # the two float32 costs added in float32
            old = dist[t]
            if not nd < old:
                continue
            if old < np.inf:  # queued further on: out of that bucket's list first
                if prv[t] >= 0:
                    nxt[prv[t]] = nxt[t]
                else:
                    head[int(old * per_width) & last] = nxt[t]
                if nxt[t] >= 0:
                    prv[nxt[t]] = prv[t]
            else:
                queued += 1
            dist[t] = nd
            s = int(nd * per_width) & last
            nxt[t], prv[t] = head[s], -1
            if head[s] >= 0:
                prv[head[s]] = t
            head[s] = t
    queue[0], queue[1] = b, queued
    return settled


@nb.njit(cache=True)
def bucket_width(cell, lo):
    """The buckets' width (m): half the cheapest move, for cells of ``cell`` m whose cheapest cost is ``lo``."""
    return 0.5 * cell * lo


@nb.njit(cache=True)
def bucket_count(cell, lo, hi):
    """The buckets used round and round: the power of two past the dearest move's span (and three more)."""
    return 1 << int(math.ceil(math.log2(math.ceil(SQRT2 * cell * hi / bucket_width(cell, lo)) + 3)))


@nb.njit(cache=True, inline="always")
def _bound(lo, hi, ok, c):
    """(lo, hi, ok) taking in one more walkable cost ``c``: the cheapest, the dearest, and all positive and
    finite (NaN is not)."""
    return min(lo, c), max(hi, c), ok and c > 0.0 and c < np.inf


@nb.njit(cache=True)
def cost_bounds(walkable, cost):
    """The cheapest and the dearest walkable cost (inf, 0 with none walkable), and whether every walkable cost
    is positive and finite (NaN is not)."""
    nz, nx = walkable.shape
    lo, hi, ok = np.inf, 0.0, True
    for i in range(nz):
        for j in range(nx):
            if walkable[i, j]:
                lo, hi, ok = _bound(lo, hi, ok, np.float64(cost[i, j]))
    return lo, hi, ok


COST_ROWS = 32  # rows of a block that :func:`weighted_cost` takes at a time, the blocks in parallel


@nb.njit(cache=True, parallel=True)
def weighted_cost(walkable, cost, factor, out):
    """``out`` (nz, nx) float32 = ``cost`` times ``factor`` (as numpy's product of those dtypes, rounded to
    float32) in one parallel pass; returns :func:`cost_bounds` of ``out`` and whether every factor is >= 1 (NaN
    is not)."""
    nz, nx = walkable.shape
    blocks = (nz + COST_ROWS - 1) // COST_ROWS
    lows, highs = np.full(blocks, np.inf), np.zeros(blocks)
    fine, raised = np.ones(blocks, np.bool_), np.ones(blocks, np.bool_)
    for b in nb.prange(blocks):
        lo, hi, ok, up = np.inf, 0.0, True, True
        for i in range(b * COST_ROWS, min(nz, b * COST_ROWS + COST_ROWS)):
            for j in range(nx):
                f = factor[i, j]
                up = up and f >= 1.0
                c = np.float32(np.float64(cost[i, j]) * np.float64(f))
                out[i, j] = c
                if walkable[i, j]:
                    lo, hi, ok = _bound(lo, hi, ok, np.float64(c))
        lows[b], highs[b], fine[b], raised[b] = lo, hi, ok, up
    return lows.min() if blocks else np.inf, highs.max() if blocks else 0.0, fine.all(), raised.all()


@nb.njit(cache=True)
def cost_range(walkable, cost):
    """:func:`cost_bounds`' cheapest and dearest walkable cost; ValueError for a grid of 2**31 cells or more, a
    walkable cost not positive and finite, or costs more than ``MAX_COST_RATIO`` apart."""
    nz, nx = walkable.shape
    if nz * nx >= 2 ** 31:
        raise ValueError("distance_field: a grid of 2**31 cells or more")
    lo, hi, ok = cost_bounds(walkable, cost)
    if not ok:
        raise ValueError("distance_field: a walkable cell's cost is not positive and finite")
    if hi > MAX_COST_RATIO * lo:
        raise ValueError("distance_field: the dearest walkable cost is more than MAX_COST_RATIO times the cheapest")
    return lo, hi


@nb.njit(cache=True)
def _distance_field(moves, walkable, cost, lo, hi, goal_i, goal_j, cell, out):
    """:func:`distance_field` with the cells' :func:`open_moves` and :func:`cost_range` given (the flow fields
    share them)."""
    nz, nx = walkable.shape
    out[:, :] = np.inf
    if not walkable[goal_i, goal_j]:
        return 0
    n, width = nz * nx, bucket_width(cell, lo)
    dist, nxt, prv = np.empty(n), np.empty(n, np.int32), np.empty(n, np.int32)
    head, queue = np.empty(bucket_count(cell, lo, hi), np.int32), np.empty(2, np.int64)
    start_buckets(goal_i * nx + goal_j, dist, head, nxt, prv, queue)
    _settle_by_buckets(np.ascontiguousarray(moves).reshape(-1), np.ascontiguousarray(cost).reshape(-1), nx, cell,
                       dist, width, head, nxt, prv, queue, n)
    out[:, :] = dist.reshape((nz, nx))
    return 1


@nb.njit(cache=True)
def distance_field(walkable, cost, blocked, goal_i, goal_j, cell, out):
    """Dijkstra distances (m, weighted) from one goal cell over 8-connected walkable cells.

    A move between two cells costs its length times the mean of their
    ``cost`` (nz, nx) float32 (>= 1 as the flow fields build it; any
    positive finite cost works); bit k
    of ``blocked`` (nz, nx) uint8 refuses the move to neighbour
    ``MOVES[k]`` (a wall between the centres, however thin).
    Diagonal moves need both orthogonal neighbours walkable (no corner
    cutting). Unreachable cells get +inf. ``out`` (nz, nx) float32; the
    search itself runs in float64.
    Returns 1, or 0 when the goal cell is not walkable.

    The queue is Dial's buckets rather than a heap: buckets half the
    cheapest move wide, so a cell's move never lands in its own bucket
    and every cell of the current bucket is final whatever the order they
    are taken in; cells are taken bucket by bucket (the list of buckets
    reused round and round: none is further ahead than the dearest move).
    Each cell's distance is then the least of its settled neighbours'
    distances plus the move, the same float64 sums a heap takes, so the
    result is the heap's bit for bit (a test compares the two), in O(1) a
    cell instead of O(log n). The buckets span the dearest move, so the
    costs of walkable cells may differ by ``MAX_COST_RATIO`` at most
    (ValueError beyond it; :meth:`FlowField.recompute` and the navigation
    plugin refuse such costs first, with the engine's error).
    """
    moves = np.empty(walkable.shape, np.uint8)
    open_moves(walkable, blocked, moves)
    lo, hi = cost_range(walkable, cost)
    return _distance_field(moves, walkable, cost, lo, hi, goal_i, goal_j, cell, out)


def _move_headings() -> np.ndarray:
    """The heading (rad, [0, 2 pi)) of each of the 8 moves: x along columns (j), z along rows (i)."""
    out = np.empty(8)
    for k, (di, dj) in enumerate(MOVES):
        h = math.atan2(float(dj), float(di))
        out[k] = h + 2.0 * math.pi if h < 0.0 else h
    return out


MOVE_HEADINGS = _move_headings()
NO_MOVE = 8  # the way of a cell with no lower neighbour (the goal, or unreachable): head straight for the goal
WAY_HEADINGS = np.append(MOVE_HEADINGS, np.nan).astype(np.float32)  # heading of each way a built field holds


@nb.njit(cache=True, inline="always")
def _descend_row(flat, moves, i, nx, offset, out):
    """:func:`_descent_ways` of row ``i``: ``flat`` the distances row-major, ``offset`` the moves' steps in
    it (:func:`_move_offsets`), ``out`` (nz, nx) uint8."""
    for j in range(nx):
        c = i * nx + j
        best, way, bits = flat[c], -1, moves[i, j]
        for k in range(8):
            if (bits >> k) & 1 and flat[c + offset[k]] < best:
                best, way = flat[c + offset[k]], k
        out[i, j] = NO_MOVE if way < 0 else way


@nb.njit(cache=True)
def _descent_ways(dist, moves, out):
    """:func:`descent_ways` with the cells' :func:`open_moves` given (moves onto unwalkable cells, whose
    distance is +inf, are never the lowest: leaving them out changes nothing)."""
    nz, nx = dist.shape
    flat = np.ascontiguousarray(dist).reshape(-1)
    offset, _ = _move_offsets(nx, 1.0)
    for i in range(nz):
        _descend_row(flat, moves, i, nx, offset, out)


@nb.njit(cache=True)
def descent_ways(dist, walkable, blocked, out):
    """The move (k of :data:`MOVES`, heading ``MOVE_HEADINGS[k]``) towards the lowest neighbour of each cell
    into ``out`` (nz, nx) uint8 (moves ``blocked`` refused, as in :func:`distance_field`; ties: the first
    move); ``NO_MOVE`` at the goal and where unreachable."""
    moves = np.empty(walkable.shape, np.uint8)
    open_moves(walkable, blocked, moves)
    _descent_ways(dist, moves, out)


@nb.njit(cache=True, parallel=True)
def flow_fields(walkable, cost, blocked, cells, which, cell, distance, way):
    """:func:`distance_field` and :func:`descent_ways` of the goals ``which`` (m,) int64, in parallel.

    cells (k, 2) int64: each goal's (row, column), walkable (checked by the
    caller); distance (k, nz, nx) float32 and way (k, nz, nx) uint8 are
    written for the listed goals only. Returns how many listed goals were
    not walkable (left all +inf / ``NO_MOVE``).
    """
    moves = np.empty(walkable.shape, np.uint8)
    open_moves(walkable, blocked, moves)
    lo, hi = cost_range(walkable, cost)
    bad = 0
    for t in nb.prange(which.shape[0]):
        g = which[t]
        if _distance_field(moves, walkable, cost, lo, hi, cells[g, 0], cells[g, 1], cell, distance[g]) == 0:
            bad += 1
        _descent_ways(distance[g], moves, way[g])
    return bad


SETTLE_UNITS = 8  # a field's work units for a cell settled by Dijkstra: a cell descended is 1, converted 1/4
CONVERT_CELLS = 4  # (on this host a settled cell took about 8 times a descended one)


@nb.njit(cache=True)
def field_work(nz, nx, walkable):
    """A field's work in :func:`advance_fields`' units: ``walkable`` cells settled at most, every row converted
    and descended."""
    return SETTLE_UNITS * walkable + nz * (nx // CONVERT_CELLS + 1) + nz * nx


@nb.njit(cache=True, parallel=True)
def advance_fields(moves, cost, cell, width, dist, head, nxt, prv, state, distance, way, budget):
    """Go on with m goals' fields (one a thread), each by at most ``budget`` units of work; returns how many are
    not finished.

    The work of a field (:func:`field_work` units) is its Dijkstra (:func:`_settle_by_buckets`), then its
    rows turned to float32 ``distance``, then descended to ``way`` (:func:`_descend_row`), each weighed by
    what it costs (:data:`SETTLE_UNITS`): the fields of :func:`flow_fields`, bit for bit, in as many calls as
    the budget makes.
    ``moves`` (nz, nx) uint8 :func:`open_moves`, ``cost`` (nz, nx) float32 (C order) and ``width``
    (:func:`bucket_width`) are the batch's; per field ``dist`` (m, n) float64, ``head`` (m, buckets) int32,
    ``nxt`` and ``prv`` (m, n) int32 and ``state`` (m, 3) int64 [bucket, cells queued, rows done of 2 nz] as
    :func:`start_buckets` left them (rows 0); ``distance`` (m, nz, nx) float32 and ``way`` (m, nz, nx) uint8,
    written.
    """
    nz, nx = moves.shape
    flat_moves, flat_cost = moves.reshape(-1), cost.reshape(-1)
    offset, _ = _move_offsets(nx, 1.0)
    left = 0
    for t in nb.prange(state.shape[0]):
        spent = 0
        if state[t, 1] > 0:
            cells = (budget + SETTLE_UNITS - 1) // SETTLE_UNITS
            spent = SETTLE_UNITS * _settle_by_buckets(flat_moves, flat_cost, nx, cell, dist[t], width, head[t],
                                                      nxt[t], prv[t], state[t], cells)
        while state[t, 1] == 0 and state[t, 2] < 2 * nz and spent < budget:
            r = state[t, 2]
            if r < nz:
                for j in range(nx):
                    distance[t, r, j] = dist[t, r * nx + j]
                spent += nx // CONVERT_CELLS + 1
            else:
                _descend_row(distance[t].reshape(-1), moves, r - nz, nx, offset, way[t])
                spent += nx
            state[t, 2] = r + 1
        if state[t, 2] < 2 * nz:
            left += 1
    return left


@nb.njit(cache=True, inline="always")
def wrap_angle(a):
    """float32 angle within one turn of [0, 2 pi) brought into [0, 2 pi)."""
    if a < 0.0:
        a += TWO_PI
    elif a >= TWO_PI:
        a -= TWO_PI
    return a if a < TWO_PI and a >= 0.0 else np.float32(0.0)


@nb.njit(cache=True, inline="always")
def arrival_distance(agent_id, goal, arrival, spread):
    """Where agent ``agent_id`` counts as arrived at ``goal``: a fixed value in [arrival, arrival + spread)."""
    u = ((agent_id * 0.6180339887498949 + goal * 0.7548776662466927) % 1.0 + 1.0) % 1.0
    return arrival + spread * u


@nb.njit(cache=True, parallel=True)
def steer(position, bearing, goal, ids, goals_xz, field, rules, arrived, velocity, speed, waited):
    """Turn each agent towards its goal by at most ``max_turn`` rad; flag arrivals, and agents out of patience
    (the parameters are ``rules``', :class:`GoalRules`).

    ``waited`` (n,) float32 (written) counts the seconds an agent has
    walked slower than ``slow`` of its ``speed`` (n,) float32 (its
    ``velocity`` (n, 2) float32, averaged over the last moments), 0 once
    it walks faster; past ``patience`` s it is flagged ``GAVE_UP`` (it gives up this
    goal for another, and its count restarts).

    position (n, 3) float32, bearing (n,) float32 (written: the way each agent means to walk), goal (n,) int32,
    ids (n,) int64 (each agent's arrival distance, :func:`arrival_distance`),
    goals_xz (k, 2) float64, field the goals' :class:`HeadingField`,
    arrived (n,) uint8 (written: 0, ``ARRIVED`` within its arrival
    distance, or ``GAVE_UP``; arrival first). An agent whose goal
    is outside 0..k-1 is left untouched; returns how many there were (the
    system refuses such goals before, so this is a last guard, never a read
    out of bounds).
    """
    ways, headings, x0, z0, inv_cell = field.way, field.headings, field.x0, field.z0, field.inv
    arrival, spread, max_turn, dt, patience = rules.arrival, rules.spread, rules.max_turn, rules.dt, rules.patience
    slow_fraction = rules.slow
    nz, nx, known = ways.shape[1], ways.shape[2], headings.shape[0]
    bad = 0
    for r in nb.prange(position.shape[0]):
        g = goal[r]
        if g < 0 or g >= goals_xz.shape[0]:
            arrived[r] = 0
            bad += 1
            continue
        x, z = position[r, 0], position[r, 2]
        gx, gz = goals_xz[g, 0], goals_xz[g, 1]
        v2 = np.float64(velocity[r, 0]) ** 2 + np.float64(velocity[r, 1]) ** 2
        slow = v2 < (slow_fraction * np.float64(speed[r])) ** 2
        wait = np.float64(waited[r]) + dt if slow else 0.0
        reach = arrival_distance(ids[r], g, arrival, spread)
        arrived[r] = ARRIVED if (x - gx) ** 2 + (z - gz) ** 2 < reach * reach else (GAVE_UP if wait > patience else 0)
        waited[r] = 0.0 if arrived[r] != 0 else np.float32(wait)  # still steered for this goal: with one goal it stays
        fi, fj = (z - z0) * inv_cell, (x - x0) * inv_cell
        desired = np.nan
        if fi >= 0.0 and fj >= 0.0 and fi < nz and fj < nx:  # floats first: int() of 1e19 overflows
            c = ways[g, int(fi), int(fj)]
            desired = headings[c] if c >= 0 and c < known else np.nan
        if not math.isfinite(desired):
            desired = math.atan2(gx - x, gz - z)
            if desired < 0.0:
                desired += 2.0 * math.pi
        h = np.float64(bearing[r])
        delta = desired - h  # both in [0, 2 pi): one correction brings delta into [-pi, pi]
        if delta > math.pi:
            delta -= 2.0 * math.pi
        elif delta < -math.pi:
            delta += 2.0 * math.pi
        delta = min(max(delta, -max_turn), max_turn)
        bearing[r] = wrap_angle(np.float32(h + delta))
    return bad
