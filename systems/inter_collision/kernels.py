"""Numba kernels of the inter-collision grid: a cell list, steering, and the step resolution.

The cell list is one counting sort of the rows by their cell's row-major
index (i * nx + j), so the rows of one cell, and of a run of cells along
a grid row, are contiguous: the steering reads each grid row of its
window as one run, and the step resolution a tile as one run per grid
row.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from engine.city.heightmap import clamped_index
from engine.city.walls import point_segment_d2, step_clear, surely_clear
from engine.errors import InvalidValueError

GOLDEN = 0.6180339887498949


class CellList(NamedTuple):
    """The cell list as the kernels take it: ``order[starts[k]:starts[k + 1]]`` are the rows in cell
    k = i * nx + j, of 1 / ``inv`` m from (x0, z0); ``order`` (n,) and ``starts`` (nz * nx + 1,) integers
    (:func:`register` writes both)."""

    order: np.ndarray
    starts: np.ndarray
    x0: float
    z0: float
    inv: float
    nz: int
    nx: int


class Tiling(NamedTuple):
    """The step resolution's tiles: ``cpt`` cells a side, ``ntz`` rows of ``ntx`` tiles over the grid (the last
    row and column cut short by its edge)."""

    cpt: int
    ntz: int
    ntx: int


class GoalField(NamedTuple):
    """What the steering scores directions by: each row's ``goal`` (n,) int32 and the goals' walking
    ``distance`` (k, nz, nx) float32 on cells of 1 / ``inv`` m from (x0, z0); an empty ``goal``: no field."""

    goal: np.ndarray
    distance: np.ndarray
    x0: float
    z0: float
    inv: float


class SteerRules(NamedTuple):
    """The steering's numbers (:func:`steer` says what each does): m, s and counts as named there; ``phase`` is
    the step number the look rota counts from, ``relax`` the share of the way to the preferred speed one step
    may gain in a queue. Numbers only, so the helpers in the parallel loop may take it whole (an array taken
    out of a tuple there costs numba a reference count: :class:`engine.city.walls.WallGrid` states the rule)."""

    sight: float
    headway: float
    repulsion: float
    passing: float
    look_behind: float
    wall_sight: float
    max_neighbours: int
    free_time: float
    every: int
    phase: int
    relax: float
    keep_right: float


SCAN_CHUNKS = 64  # parallel tasks of the sums over the cells: several per thread, so a busy core delays less
PARALLEL_CELLS = 1 << 18  # grids of fewer cells sort on one thread (waking the others would cost more)


def register(position, cells, keys):
    """Sort rows into the :class:`CellList` ``cells``: ``order[starts[k]:starts[k + 1]]`` are the rows in cell
    k = i * nx + j.

    position (n, 3) float32; a position off the grid (or NaN) counts in the
    nearest edge cell. keys (n,) and cells.order (n,) are written; cells.starts
    (nz * nx + 1,) is overwritten (the grid's are int32,
    :data:`systems.inter_collision.system.INDEX`; any integer type that
    holds n and nz * nx works); other sizes are refused
    (:class:`InvalidValueError`) before the kernel writes out of bounds.
    A cell's rows are in row order.
    One counting sort: the keys, a count per cell, the prefix sum over the
    cells, then the rows placed with ``starts[k + 1]`` as cell k's cursor
    (it ends as the cell's end: no copy of ``starts``). On a grid of
    ``PARALLEL_CELLS`` or more (most cells empty in a sparse crowd, so the
    passes over the cells cost more than the rows) the keys, the zeroing
    and the sum run in parallel; the same output either way.
    """
    n = position.shape[0]
    order, starts, nz, nx = cells.order, cells.starts, cells.nz, cells.nx
    if keys.shape[0] != n or order.shape[0] != n or starts.shape[0] != nz * nx + 1:
        raise InvalidValueError(f"register needs keys and order of {n} rows and starts of {nz * nx + 1} (nz * nx + 1), "
                                f"got {keys.shape[0]}, {order.shape[0]} and {starts.shape[0]}")
    sort = _register_parallel if starts.shape[0] - 1 >= PARALLEL_CELLS else _register_serial
    sort(position, cells.x0, cells.z0, cells.inv, nz, nx, keys, starts, order)  # arrays it writes not in a tuple


@nb.njit(cache=True, inline="always")
def _cell_key(position, r, gx0, gz0, inv, nz, nx):
    """The row-major index of the cell holding row r (off the grid or NaN: the nearest edge cell)."""
    i = clamped_index((np.float64(position[r, 2]) - gz0) * inv, nz)
    j = clamped_index((np.float64(position[r, 0]) - gx0) * inv, nx)
    return i * nx + j


@nb.njit(cache=True, inline="always")
def _count(keys, starts):
    """starts[k + 1] += the rows of key k."""
    for r in range(keys.shape[0]):
        starts[keys[r] + 1] += 1


@nb.njit(cache=True, inline="always")
def _sum_cells(starts, lo, hi, before):
    """starts[k + 1] for cells lo..hi-1, counts, become the rows before cell k (``before`` ahead of lo);
    returns the rows before hi."""
    for k in range(lo, hi):
        count = starts[k + 1]
        starts[k + 1] = before
        before += count
    return before


@nb.njit(cache=True, inline="always")
def _place(keys, starts, order):
    """Each row into its cell's next place, ``starts[k + 1]`` the cursor of cell k."""
    for r in range(keys.shape[0]):
        k = keys[r]
        order[starts[k + 1]] = r
        starts[k + 1] += 1


@nb.njit(cache=True)
def _register_serial(position, gx0, gz0, inv, nz, nx, keys, starts, order):
    """:func:`register` on one thread."""
    for r in range(position.shape[0]):
        keys[r] = _cell_key(position, r, gx0, gz0, inv, nz, nx)
    starts[:] = 0
    _count(keys, starts)
    _sum_cells(starts, 0, starts.shape[0] - 1, 0)
    _place(keys, starts, order)


@nb.njit(cache=True, parallel=True)
def _register_parallel(position, gx0, gz0, inv, nz, nx, keys, starts, order):
    """:func:`register` with the keys, the zeroing and the sum over the cells in parallel."""
    count = starts.shape[0] - 1
    for r in nb.prange(position.shape[0]):
        keys[r] = _cell_key(position, r, gx0, gz0, inv, nz, nx)
    chunks = min(SCAN_CHUNKS, count)
    size = (count + chunks - 1) // chunks
    starts[0] = 0
    for c in nb.prange(chunks):  # starts[k + 1] for the cells k of chunk c: no two chunks write one place
        starts[c * size + 1:min((c + 1) * size, count) + 1] = 0
    _count(keys, starts)
    total = np.zeros(chunks + 1, np.int64)  # rows in the cells of the chunks before
    for c in nb.prange(chunks):
        s = 0
        for k in range(c * size, min((c + 1) * size, count)):
            s += starts[k + 1]
        total[c + 1] = s
    for c in range(chunks):
        total[c + 1] += total[c]
    for c in nb.prange(chunks):
        _sum_cells(starts, c * size, min((c + 1) * size, count), total[c])
    _place(keys, starts, order)


@nb.njit(cache=True, inline="always")
def _window(x, z, reach, gx0, gz0, inv, nz, nx):
    """Cell rows and columns (i0, i1, j0, j1), inclusive, within ``reach`` of (x, z), clamped to the grid."""
    i0 = clamped_index((z - reach - gz0) * inv, nz)
    i1 = clamped_index((z + reach - gz0) * inv, nz)
    j0 = clamped_index((x - reach - gx0) * inv, nx)
    j1 = clamped_index((x + reach - gx0) * inv, nx)
    return i0, i1, j0, j1


@nb.njit(cache=True, inline="always")
def _pair_angle(a, b):
    """A direction (rad) for two agents at one point: a fixed function of the pair, opposite for (b, a)."""
    lo, hi = min(a, b), max(a, b)
    u = ((lo * 7919 + hi * 104729) * GOLDEN) % 1.0
    return 2.0 * math.pi * u + (0.0 if a < b else math.pi)


@nb.njit(cache=True, inline="always")
def wall_contact(walls_starts, walls_items, segments, wx0, wz0, winv, wnz, wnx, x, z, dirs, first, m, radius,
                 horizon):
    """How far a disc at (x, z) moves along each unit direction (dirs[0, a], dirs[1, a]), a in first..m-1, before
    touching a wall listed in its cell: written to dirs[4, a], ``horizon`` if never; 0 off the wall grid, or when
    it already touches a wall and moves into it (dirs[5] marks those as the walls are taken in turn).

    One pass over the cell's walls serves all the directions. Only the
    walls of the agent's own wall-grid cell are seen (those within the
    grid's reach), so ``horizon`` + radius should not exceed it. The walls
    are taken in :func:`_touch_walls`, a call of its own (where a cell
    lists any): inlined at the steering's three places, they were a large
    part of the steering's compile time
    (``docs/report/compile_time_wall_contact_split.txt``).
    """
    fi, fj = (z - wz0) * winv, (x - wx0) * winv
    if not (fi >= 0.0 and fj >= 0.0 and fi < wnz and fj < wnx):
        for a in range(first, m):
            dirs[4, a] = 0.0
        return
    for a in range(first, m):
        dirs[4, a], dirs[5, a] = horizon, 0.0
    c = int(fi) * wnx + int(fj)
    if walls_starts[c] < walls_starts[c + 1]:
        _touch_walls(walls_starts, walls_items, segments, c, x, z, dirs, first, m, radius)


@nb.njit(cache=True)
def _touch_walls(walls_starts, walls_items, segments, c, x, z, dirs, first, m, radius):
    """:func:`wall_contact`'s pass over the walls of wall cell ``c`` (dirs[4] and dirs[5] set for no wall)."""
    r2 = radius * radius
    for k in range(walls_starts[c], walls_starts[c + 1]):  # the loops over directions are selects, not branches
        s = walls_items[k]
        ax, az, bx, bz = segments[s, 0], segments[s, 1], segments[s, 2], segments[s, 3]
        for e in range(2):  # the end caps
            cx, cz = (ax, az) if e == 0 else (bx, bz)
            px, pz = x - cx, z - cz
            q = px * px + pz * pz - r2
            if q <= 0.0:  # touching it: moving into it is marked
                for a in range(first, m):
                    b = px * dirs[0, a] + pz * dirs[1, a]
                    dirs[5, a] = 1.0 if b < 0.0 else dirs[5, a]
                continue
            for a in range(first, m):
                b = px * dirs[0, a] + pz * dirs[1, a]
                disc = b * b - q
                cap = -b - math.sqrt(max(disc, 0.0))
                free = dirs[4, a]
                dirs[4, a] = min(free, cap) if (b < 0.0) & (disc >= 0.0) else free
        sx, sz = bx - ax, bz - az
        length = math.sqrt(sx * sx + sz * sz)
        if length == 0.0:
            continue
        sx, sz = sx / length, sz / length
        nx_, nz_ = -sz, sx
        side = (x - ax) * nx_ + (z - az) * nz_  # signed distance from the wall's line
        along = (x - ax) * sx + (z - az) * sz
        if abs(side) < radius and along >= 0.0 and along <= length:  # touching it: moving into it is marked
            for a in range(first, m):
                toward = dirs[0, a] * nx_ + dirs[1, a] * nz_
                dirs[5, a] = 1.0 if side * toward < 0.0 else dirs[5, a]
            continue
        for a in range(first, m):
            ux, uz = dirs[0, a], dirs[1, a]
            toward = ux * nx_ + uz * nz_
            t = (abs(side) - radius) / (abs(toward) if toward != 0.0 else 1.0)  # (used only moving towards it)
            hit = along + t * (ux * sx + uz * sz)
            free = dirs[4, a]
            dirs[4, a] = min(free, t) if (side * toward < 0.0) & (hit >= 0.0) & (hit <= length) else free
    for a in range(first, m):
        if dirs[5, a] != 0.0:
            dirs[4, a] = 0.0


@nb.njit(cache=True, inline="always")
def _distance_at(distance, g, fx0, fz0, finv, x, z):
    """Walking distance to goal ``g`` from the field cell holding (x, z); inf off the field or for a bad goal."""
    fi, fj = (z - fz0) * finv, (x - fx0) * finv
    if g < 0 or g >= distance.shape[0] or not (fi >= 0.0 and fj >= 0.0 and fi < distance.shape[1]
                                                and fj < distance.shape[2]):
        return math.inf
    return np.float64(distance[g, int(fi), int(fj)])


BLOCK = 256  # rows per parallel task of the steering (its scratch is allocated once per block)
DEEP = 0.5  # centres closer than half the sum of radii: only pushed apart, not weighed as neighbours
WALK_ON = 0.7  # cos of the largest turn from the plan that still counts as walking on (about 45 deg)
STREAM = 3  # those within CLOSE going my way, less those coming at me, that make a queue or stream to speed up in
ONCOMING = 0.3  # m/s: a neighbour coming at me faster than this (along my plan) calls for keep_right
ASIDE = 0.15  # m per rad: a blocked agent's side-step to the right counts keep_right x this x its angle freer
CLOSE = 1.0  # m: the neighbours counted for STREAM are those nearer than this
N_X, N_Z, N_C, N_DW, N_W2, N_WX, N_WZ, N_G, N_M, N_S = range(10)  # scratch rows: d, |d|^2 - l^2, d.w, |w|^2, w,
# unshifted gap; and :func:`_free_along`'s distances to each (moving, standing)


@nb.njit(cache=True, inline="always")
def _free_along(scratch, count, ux, uz, v0, horizon):
    """How far I walk along u (unit) before touching a stored neighbour, ``horizon`` if never: (at v0 among the
    neighbours moving, how far along u at unit speed among them as they stand now).

    The neighbour at d moving at w: relative position d + (w - v0 u) t,
    contact when its length reaches the sum of radii l (from the stored
    dot products); standing, w = 0. Already closer than l: 0 when the two
    approach, else free. Each neighbour's two distances go to rows ``N_M``
    and ``N_S`` of ``scratch`` first (one pass in vector lanes), then their
    minimum is taken in order.
    """
    met, met_standing = False, False
    for k in range(count):  # each neighbour's distances into rows N_M, N_S (horizon: never met), in vector lanes
        du = scratch[N_X, k] * ux + scratch[N_Z, k] * uz
        c = scratch[N_C, k]
        b = scratch[N_DW, k] - v0 * du
        a = scratch[N_W2, k] - 2.0 * v0 * (scratch[N_WX, k] * ux + scratch[N_WZ, k] * uz) + v0 * v0
        close = c <= 0.0  # closer than l already: approaching, nothing is free
        met, met_standing = met | (close & (b < 0.0)), met_standing | (close & (du > 0.0))
        disc = b * b - a * c
        meet = v0 * (-b - math.sqrt(max(disc, 0.0))) / (a if a > 0.0 else 1.0)  # (the division never by 0)
        scratch[N_M, k] = meet if (c > 0.0) & (b < 0.0) & (a > 0.0) & (disc >= 0.0) else horizon
        disc = du * du - c
        ahead = du - math.sqrt(max(disc, 0.0))
        scratch[N_S, k] = ahead if (c > 0.0) & (du > 0.0) & (disc >= 0.0) else horizon
    moving, standing = horizon, horizon
    for k in range(count):  # the nearest (a minimum in order: not reordered into lanes)
        moving, standing = min(moving, scratch[N_M, k]), min(standing, scratch[N_S, k])
    return 0.0 if met else moving, 0.0 if met_standing else standing


@nb.njit(cache=True, inline="always")
def _ahead_run(lo, hi, cell, gx0, x, ex, rz, least):
    """The cells lo..hi of a grid row whose centres lie at least ``least`` ahead along e (``rz``: the row's
    part of that dot product): a run, since the test is monotone in the column; (lo, hi) with lo > hi: none.
    Found by bisection on the very expression a per-cell test evaluates, so it selects the same cells."""
    a = not (((lo + 0.5) * cell + gx0 - x) * ex + rz < least)
    b = not (((hi + 0.5) * cell + gx0 - x) * ex + rz < least)
    if a and b:
        return lo, hi
    if not a and not b:
        return hi + 1, hi
    first, last = lo, hi  # the boundary is between them: a run at the end that passes
    while last - first > 1:
        mid = (first + last) // 2
        if (not (((mid + 0.5) * cell + gx0 - x) * ex + rz < least)) == b:
            last = mid
        else:
            first = mid
    return (last, hi) if b else (lo, first)


@nb.njit(cache=True, inline="always")
def _seen(rules, dx, dz, d2, limit, ex, ez):
    """Whether a neighbour at (dx, dz) from me (d2 its square, ``limit`` the sum of radii) is seen: within sight
    and no more than ``look_behind`` behind me along e, or overlapping me."""
    if d2 > (rules.sight + limit) ** 2:
        return False
    return not (dx * ex + dz * ez < -rules.look_behind and d2 >= limit * limit)


@nb.njit(cache=True, inline="always")
def _coming(oncoming, skipped, rules, r, x, z, ri, r_max, ex, ez, packed, order, starts, gx0, gz0, inv, nz, nx):
    """How many the gather saw coming at me (``oncoming``), or, where it stopped at the 3 x 3 cells
    (``skipped``: :func:`_nearest_held`) and saw none, whether anyone seen (:func:`_seen`; not deeply
    overlapping me: those only push) comes at me faster than ``ONCOMING`` along e over every cell of the window:
    so keeping right counts all seen, on any cell size. Nothing to scan when ``keep_right`` is 0."""
    if not skipped or oncoming > 0 or rules.keep_right == 0.0:
        return oncoming
    return _scan_coming(rules, r, x, z, ri, r_max, ex, ez, packed, order, starts, gx0, gz0, inv, nz, nx)


@nb.njit(cache=True)
def _scan_coming(rules, r, x, z, ri, r_max, ex, ez, packed, order, starts, gx0, gz0, inv, nz, nx):
    """:func:`_coming`'s scan of the window (a call of its own: it is rare, and inlined twice it cost the
    steering's compile)."""
    i0, i1, j0, j1 = _window(x, z, rules.sight + ri + r_max + 1e-6, gx0, gz0, inv, nz, nx)
    for i in range(i0, i1 + 1):
        for k in range(starts[i * nx + j0], starts[i * nx + j1 + 1]):
            if order[k] == r:
                continue
            dx, dz = np.float64(packed[k, 0]) - x, np.float64(packed[k, 1]) - z
            d2 = dx * dx + dz * dz
            limit = ri + np.float64(packed[k, 2])
            if not _seen(rules, dx, dz, d2, limit, ex, ez) or d2 < DEEP * DEEP * limit * limit:
                continue
            if np.float64(packed[k, 3]) * ex + np.float64(packed[k, 4]) * ez < -ONCOMING:
                return 1
    return 0


@nb.njit(cache=True, inline="always")
def _gather(rules, r, x, z, ri, ex, ez, packed, order, k0, k1, scratch, count, px, pz, along, oncoming):
    """Take the rows order[k0:k1] within sight and no more than ``look_behind`` behind (along e; the
    :class:`SteerRules` ``rules``) into ``scratch`` (the nearest ``max_neighbours``) and add the push apart of
    those overlapping agent ``r`` (wherever they are) to (px, pz), and to ``along`` the count of those within
    1 m moving my way (along e) less those moving against it, and to ``oncoming`` those coming at me faster
    than ``ONCOMING``; returns (count, px, pz, along, oncoming). ``packed`` (n, 5)
    float32 holds each listed row's x, z, radius and velocity in the cell list's order (a cell's neighbours in
    consecutive memory)."""
    max_neighbours = rules.max_neighbours
    for k in range(k0, k1):
        o = order[k]
        if o == r:
            continue
        dx, dz = np.float64(packed[k, 0]) - x, np.float64(packed[k, 1]) - z
        d2 = dx * dx + dz * dz
        limit = ri + np.float64(packed[k, 2])
        if not _seen(rules, dx, dz, d2, limit, ex, ez):
            continue
        if d2 < limit * limit:  # overlapping (spawned in one spot): push apart
            d = math.sqrt(d2)
            if d < 1e-9:
                a = _pair_angle(r, o)
                ux, uz = math.sin(a), math.cos(a)
            else:
                ux, uz = dx / d, dz / d
            push = rules.repulsion * (limit - d) / limit
            px -= push * ux
            pz -= push * uz
            if d2 < DEEP * DEEP * limit * limit:
                continue  # and only push: weighed, a heap would block every way out of it
        gap, slot = d2 - limit * limit, count
        wx, wz = np.float64(packed[k, 3]), np.float64(packed[k, 4])
        w_e = wx * ex + wz * ez  # > 0: moving my way
        if w_e < -ONCOMING:
            oncoming += 1
        if d2 < CLOSE * CLOSE:  # a close one moving my way (a queue, a stream) or against me
            along += 1 if w_e > 0.0 else (-1 if w_e < 0.0 else 0)
        if count == max_neighbours:  # full (a dense crowd): it takes the place of the furthest, if nearer
            slot, worst = -1, gap
            for q in range(count):
                if scratch[N_G, q] > worst:
                    slot, worst = q, scratch[N_G, q]
            if slot < 0:
                continue
        scratch[N_G, slot] = gap
        if w_e < 0.0:  # oncoming: judged further to its left (not when close)
            shift = rules.passing * min(max(math.sqrt(d2) / limit - 1.0, 0.0), 1.0) * limit
            dx += shift * ez
            dz -= shift * ex
        scratch[N_X, slot], scratch[N_Z, slot] = dx, dz
        scratch[N_C, slot] = dx * dx + dz * dz - limit * limit
        scratch[N_DW, slot] = dx * wx + dz * wz
        scratch[N_W2, slot] = wx * wx + wz * wz
        scratch[N_WX, slot], scratch[N_WZ, slot] = wx, wz
        count = max(count, slot + 1)
    return count, px, pz, along, oncoming


@nb.njit(cache=True, inline="always")
def _nearest_held(scratch, count, x, z, ci, cj, cell, gx0, gz0, reach):
    """Whether the ``count`` neighbours held (gathered from the 3 x 3 cells round cell (ci, cj)) are the nearest
    of all: nobody outside those cells is within ``CLOSE`` or ``reach`` (r_i + r_max) of (x, z), which the stream count
    and the push apart see, nor nearer by |d|^2 - l^2 (l at most ``reach``) than the furthest held.

    Outside the 3 x 3 cells a neighbour is at least ``margin`` away (from
    (x, z) to the block's nearest side; at the grid's edge the block reaches
    further, as off-grid agents count in the edge cells, so that is a bound
    too, less a micrometre for the rounding of the cell a point is put in),
    so its gap is at least margin^2 - reach^2.
    """
    margin = min(x - (gx0 + (cj - 1) * cell), gx0 + (cj + 2) * cell - x,
                 z - (gz0 + (ci - 1) * cell), gz0 + (ci + 2) * cell - z) - 1e-6  # a micrometre for rounding
    if not margin >= max(CLOSE, reach):  # also NaN
        return False
    worst = -math.inf
    for q in range(count):
        worst = max(worst, scratch[N_G, q])
    return worst < margin * margin - reach * reach


@nb.njit(cache=True, inline="always")
def _free_along_many(scratch, count, ex, ez, cosines, sines, first, v0, horizon, dirs):
    """:func:`_free_along` for e turned by each angle ``first`` on, in one pass over the neighbours.

    Writes dirs[0, a], dirs[1, a] (the unit direction, e turned towards its
    right by the angle of cosine and sine a), dirs[2, a] (how far it is
    free among the neighbours moving) and dirs[6, a] (as they stand), bit
    for bit what :func:`_free_along` gives one direction at a time: a
    neighbour already closer than the sum of radii and approached makes 0
    (every other value is positive, so the minimum stays 0).
    """
    m = cosines.shape[0]
    for a in range(first, m):
        dirs[0, a] = ex * cosines[a] - ez * sines[a]
        dirs[1, a] = ez * cosines[a] + ex * sines[a]
        dirs[2, a] = horizon
        dirs[6, a] = horizon
    vv = v0 * v0
    for k in range(count):
        X, Z, c = scratch[N_X, k], scratch[N_Z, k], scratch[N_C, k]
        dw, w2, wx, wz = scratch[N_DW, k], scratch[N_W2, k], scratch[N_WX, k], scratch[N_WZ, k]
        if c <= 0.0:  # already closer than the sum of radii: 0 where approached
            for a in range(first, m):
                du = X * dirs[0, a] + Z * dirs[1, a]
                b = dw - v0 * du
                dirs[2, a] = 0.0 if b < 0.0 else dirs[2, a]
                dirs[6, a] = 0.0 if du > 0.0 else dirs[6, a]
            continue
        for a in range(first, m):  # branch-free (selects and unconditional stores), so it runs in vector lanes
            ux, uz = dirs[0, a], dirs[1, a]
            du = X * ux + Z * uz
            b = dw - v0 * du
            sd = du * du - c
            ahead = du - math.sqrt(max(sd, 0.0))
            standing = dirs[6, a]
            dirs[6, a] = min(standing, ahead) if (du > 0.0) & (sd >= 0.0) else standing
            q = w2 - 2.0 * v0 * (wx * ux + wz * uz) + vv
            disc = b * b - q * c
            meet = v0 * (-b - math.sqrt(max(disc, 0.0))) / (q if q > 0.0 else 1.0)  # (the division never by 0)
            moving = dirs[2, a]
            dirs[2, a] = min(moving, meet) if (b < 0.0) & (q > 0.0) & (disc >= 0.0) else moving


@nb.njit(cache=True, parallel=True)
def steer(position, velocity, step, radius, r_max, cells, walls, field, rules, angles, sides, steering, ids, dt):
    """Choose each agent's direction and speed among its neighbours (reads start positions; writes ``step``).

    After the heuristic of Moussaid, Helbing and Theraulaz (2011): agent i,
    planned direction e and speed v0 = |s| / dt, looks along directions
    rotated from e by each of ``angles`` (rad, > 0 to the right) and for
    each finds f, the distance it can walk before touching a neighbour (all
    within ``sight``, assumed to keep their velocities: :func:`_free_along`)
    or a wall (within ``wall_sight``:
    :func:`wall_contact`), at most ``sight``, and g, the free distance
    along it to the neighbours as they stand now. It walks at speed
    min(v0, g / headway) (the collision-free speed model's rule: a time gap
    to the one ahead, whatever its speed, which shapes the fundamental
    diagram and the flow through openings), so in ``free_time`` s it gets
    h = min(f, g free_time / headway) along it. It takes the direction whose
    point h ahead is nearest its goal along the goal's walking distance
    (the :class:`GoalField` ``field``), less
    0.05 h per radian turned (ties: the first in ``angles``). Scoring by
    how far the time gap lets one walk, not only by where one would touch
    a neighbour, makes a walker behind a slower one overtake where there is
    room (a slower one ahead is met late, so f alone keeps it following at
    the slower pace: platoons). Scoring by the field rather than by a point
    ahead (Moussaid's rule, kept where the agent has no field) lets a
    crowd queueing for a corner pass it wide when that is nearly as short.
    An empty ``field.goal`` or a bad goal: no field. An oncoming
    neighbour is seen ``passing`` sums of radii to its left of where it is,
    so head-on meetings keep right, and an agent comparing directions
    while it sees someone coming at it (faster than ``ONCOMING`` against
    e) scores a turn of a (rad, > 0 right) ``keep_right`` a h better (the
    custom of the road: each group takes its right-hand side), so
    counter-flows form lanes (counted among all seen, not only the
    weighed: where the gather stopped at the 3 x 3 cells, below, the
    rest are scanned for one coming, so on any cell size). People
    look ahead: a neighbour more than ``look_behind`` behind me along e
    (and not overlapping me) is not seen (a faster one catching up from
    behind is its own to avoid), a rule on the neighbour's place, not on
    its cell's, so the steering is the same on any cell size. Agents
    closer than their radii (spawned in one spot) push apart instead, with
    ``repulsion`` times the overlap over the sum of radii (a pair at one
    point along a direction fixed by the pair), and are not weighed as
    neighbours when their centres are closer than half the sum of radii
    (``DEEP``: a heap would block every way out of it). Steps straight ahead that
    are free for ``free_time`` s of walking (or ``sight``) are kept as
    planned (the common case; only the speed rule applies) when h along
    them is that long too (the time gap would not slow me). An agent
    that can walk less than 5% of ``sight`` in every direction within
    ``angles`` (a knot of people who all want to pass through each other)
    steps aside at half pace into the freest of the directions ``sides``
    (any, right first; while it sees someone coming at it, a side turned
    by s rad, > 0 right, is judged ``ASIDE`` keep_right s m freer than it
    is, so a knot in a counterflow unties to the right), so knots untie
    instead of freezing. In a queue or
    a stream (``STREAM`` more of those within 1 m going my way than coming
    at me) speeding up takes time, as in Moussaid et al.'s model (dv/dt =
    (v0 - v) / tau): a step within about 45 degrees of the plan
    (``WALK_ON``) is at most the last look's speed (``steering``'s third
    column) plus ``relax`` (dt / tau) of the way to v0 for each step since
    that look, compounded: 1 - (1 - relax)^every after a kept look (about
    ``every`` steps before), ``relax`` after one that was not kept (the
    step before). So a queue starts moving in a wave at tau's pace
    whatever the look interval, as measured ones do; slowing down, a step
    turned further (a side-step), a blocked agent's step aside, a step pushed
    apart from overlapping agents and any step among people coming at me
    (a knot of counterflow) are immediate.

    Neighbours are gathered from the 3 x 3 cells around first, then the
    rest of the cells that may hold someone within sight plus the sum of
    radii (the box of that reach round the agent; not the cells whose
    centre lies more than 0.71 cell + max(``look_behind``, r_i + r_max)
    behind, which hold nobody seen); a full list keeps the nearest (by
    |d|^2 - l^2), so in a dense crowd the ones I touch are never left out.
    The rest are not read when the 3 x 3 cells alone fill the list and nobody beyond them could be
    nearer than the furthest held (:func:`_nearest_held`): the list is the
    nearest ``max_neighbours`` of all seen either way, whatever the cell.

    ``steering`` (m, 3) float32 holds each row's last choice (cos and sin
    of its turn from the planned direction, its speed; written here; m = 0:
    none kept). With ``every`` > 1 an agent looks round only on the steps
    where (id + ``phase``) % ``every`` is 0: on the others it turns its
    fresh plan by its last turn at its last speed (at most the plan's), and
    costs next to nothing: a reaction time of ``every`` steps, as a walker
    holds its course and pace between glances (the step resolution still
    keeps every pair apart on every step). The choice of an agent pushed
    apart or blocked is not kept (its turn is zeros): it looks again at
    the next step; any other's is, slowed by the crowd or not.
    ``ids`` (n,) int64: the rows' agent ids (rows beyond it always look).

    position (n, 3) float32, velocity (n, 2) float32 (m/s, x z), step (n, 3)
    float32, radius (n,) float32, r_max its largest; ``cells`` the
    :class:`CellList` from :func:`register`; ``walls`` the
    :class:`engine.city.walls.WallGrid`; ``angles`` and ``sides`` (rad)
    float64; the numbers named above are ``rules``' (:class:`SteerRules`).
    """
    n = position.shape[0]
    order, starts, gx0, gz0, inv, nz, nx = cells.order, cells.starts, cells.x0, cells.z0, cells.inv, cells.nz, cells.nx
    walls_starts, walls_items, segments = walls.starts, walls.items, walls.segments
    wx0, wz0, winv, wnz, wnx = walls.x0, walls.z0, walls.inv, walls.nz, walls.nx
    goal, distance, fx0, fz0, finv = field.goal, field.distance, field.x0, field.z0, field.inv
    sight, headway, look_behind, wall_sight = rules.sight, rules.headway, rules.look_behind, rules.wall_sight
    max_neighbours, free_time, every, phase, relax = (rules.max_neighbours, rules.free_time, rules.every,
                                                      rules.phase, rules.relax)
    cell = 1.0 / inv
    packed = np.empty((n, 5), np.float32)  # what the neighbours are read for, in cell order (the same float32s)
    for k in nb.prange(n):
        o = order[k]
        packed[k, 0], packed[k, 1], packed[k, 2] = position[o, 0], position[o, 2], radius[o]
        packed[k, 3], packed[k, 4] = velocity[o, 0], velocity[o, 1]
    cos_a, sin_a = np.cos(angles), np.sin(angles)
    cos_s, sin_s = np.cos(sides), np.sin(sides)
    for block in nb.prange((n + BLOCK - 1) // BLOCK):
        scratch = np.empty((N_S + 1, max_neighbours))  # once per block of rows, not per agent
        dirs = np.empty((8, max(angles.shape[0], sides.shape[0])))  # per direction: u, free, field, walls, got, gap
        for r in range(block * BLOCK, min(n, (block + 1) * BLOCK)):
            sx, sz = np.float64(step[r, 0]), np.float64(step[r, 2])
            length = math.sqrt(sx * sx + sz * sz)
            if length == 0.0:
                continue
            ex, ez = sx / length, sz / length
            v0 = length / dt
            kept = (r < steering.shape[0] and r < ids.shape[0]
                    and (steering[r, 0] != 0.0 or steering[r, 1] != 0.0))
            if kept and every > 1 and (ids[r] + phase) % every != 0:  # the last look's turn and speed
                ca, sa = np.float64(steering[r, 0]), np.float64(steering[r, 1])
                speed = min(v0, np.float64(steering[r, 2]))
                step[r, 0] = np.float32(speed * dt * (ex * ca - ez * sa))
                step[r, 2] = np.float32(speed * dt * (ez * ca + ex * sa))
                continue
            plan_x, plan_z = ex, ez
            x, z, ri = np.float64(position[r, 0]), np.float64(position[r, 2]), np.float64(radius[r])
            count, along, oncoming, skipped = 0, 0, 0, False
            px, pz = 0.0, 0.0
            ci = clamped_index((z - gz0) * inv, nz)
            cj = clamped_index((x - gx0) * inv, nx)
            behind = 0.71 * cell + max(look_behind, ri + r_max)  # a cell whose centre is further behind holds
            # nobody I see: nobody within look_behind behind me, nor anyone overlapping me
            for near in range(2):  # the 3 x 3 cells around first, so a crowd fills the list with its nearest
                if near == 0:
                    i0, i1, j0, j1 = max(ci - 1, 0), min(ci + 1, nz - 1), max(cj - 1, 0), min(cj + 1, nx - 1)
                elif count >= max_neighbours and _nearest_held(scratch, count, x, z, ci, cj, cell, gx0, gz0,
                                                               ri + r_max):
                    skipped = True  # nobody further out could take a place in the list: the rest need not be read
                    break
                else:  # the cells that may hold someone within sight + r_i + r_j (and a micrometre)
                    i0, i1, j0, j1 = _window(x, z, sight + ri + r_max + 1e-6, gx0, gz0, inv, nz, nx)
                for i in range(i0, i1 + 1):
                    lo, hi = j0, j1
                    if near == 1:  # the cells not wholly behind: a run of the row (the test is monotone in j)
                        rz = ((i + 0.5) * cell + gz0 - z) * ez
                        lo, hi = _ahead_run(lo, hi, cell, gx0, x, ex, rz, -behind)
                    if near == 1 and abs(i - ci) <= 1:  # the 3 x 3 are done: the run's parts either side of them
                        runs = ((lo, min(hi, cj - 2)), (max(lo, cj + 2), hi))
                    else:  # the run of the row's cells lo..hi (the second empty)
                        runs = ((lo, hi), (hi + 1, hi))
                    for a, b in runs:
                        if a <= b:  # the cells' rows follow on in the cell list
                            count, px, pz, along, oncoming = _gather(
                                rules, r, x, z, ri, ex, ez, packed, order, starts[i * nx + a],
                                starts[i * nx + b + 1], scratch, count, px, pz, along, oncoming)
            if px != 0.0 or pz != 0.0:
                ex, ez = ex + px, ez + pz
                norm = math.sqrt(ex * ex + ez * ez)
                if norm > 1e-12:
                    ex, ez = ex / norm, ez / norm
            g = goal[r] if r < goal.shape[0] else -1
            best_score, best_f, best_x, best_z = math.inf, 0.0, ex, ez
            dirs[0, 0], dirs[1, 0] = ex, ez
            wall_contact(walls_starts, walls_items, segments, wx0, wz0, winv, wnz, wnx, x, z, dirs, 0, 1, ri,
                         wall_sight)
            f = dirs[4, 0]
            moving, standing = _free_along(scratch, count, ex, ez, v0, sight)
            f = min(sight if f >= wall_sight else f, moving)
            reach = free_time / headway  # the distance a standing gap lets me walk in free_time s, per metre of gap
            if min(f, standing * reach) >= min(sight, v0 * free_time) and px == 0.0 and pz == 0.0:
                best_f = f  # the way ahead is free for ``free_time`` s: keep the plan
            else:  # compare the directions: how far each is free, then (loads in one run) the field there
                _free_along_many(scratch, count, ex, ez, cos_a, sin_a, 1, v0, sight, dirs)
                dirs[0, 0], dirs[1, 0], dirs[2, 0], dirs[6, 0] = ex, ez, f, standing
                wall_contact(walls_starts, walls_items, segments, wx0, wz0, winv, wnz, wnx, x, z, dirs, 1,
                                  angles.shape[0], ri, wall_sight)
                for a in range(1, angles.shape[0]):
                    f = dirs[4, a]
                    dirs[2, a] = min(sight if f >= wall_sight else f, dirs[2, a])
                for a in range(angles.shape[0]):  # where I get along it: free, and at the time gap's pace
                    dirs[7, a] = dirs[6, a]
                    dirs[6, a] = min(dirs[2, a], dirs[6, a] * reach)
                oncoming = _coming(oncoming, skipped, rules, r, x, z, ri, r_max, plan_x, plan_z, packed, order,
                                   starts, gx0, gz0, inv, nz, nx)
                skipped = False  # counted over all seen now
                here = _distance_at(distance, g, fx0, fz0, finv, x, z)
                for a in range(angles.shape[0] if math.isfinite(here) else 0):
                    dirs[3, a] = _distance_at(distance, g, fx0, fz0, finv, x + dirs[6, a] * dirs[0, a],
                                              z + dirs[6, a] * dirs[1, a])
                for a in range(angles.shape[0]):
                    ux, uz, f, got = dirs[0, a], dirs[1, a], dirs[2, a], dirs[6, a]
                    if math.isfinite(here):  # progress along the goal's field, a little less for turning
                        there = dirs[3, a]
                        turn = 0.05 * abs(angles[a]) - (rules.keep_right * angles[a] if oncoming > 0 else 0.0)
                        score = there - here + turn * got if math.isfinite(there) else math.inf
                    else:  # no field here: Moussaid's distance to the point ``sight`` ahead
                        score = sight * sight + got * got - 2.0 * sight * got * cos_a[a]
                    if score < best_score:
                        best_score, best_f, best_x, best_z = score, f, ux, uz
                        standing = dirs[7, a]  # the free distance along it as they stand
            blocked = best_f < 0.05 * sight
            if blocked:  # blocked ahead: step aside into the freest way, right first, at half pace
                v0 *= 0.5
                oncoming = _coming(oncoming, skipped, rules, r, x, z, ri, r_max, plan_x, plan_z, packed, order,
                                   starts, gx0, gz0, inv, nz, nx)  # (a kept plan was not counted over all yet)
                _free_along_many(scratch, count, ex, ez, cos_s, sin_s, 0, v0, sight, dirs)
                wall_contact(walls_starts, walls_items, segments, wx0, wz0, winv, wnz, wnx, x, z, dirs, 0,
                                  sides.shape[0], ri, wall_sight)
                judged = best_f  # how free the way taken is judged, the custom of the road included
                for a in range(sides.shape[0]):
                    ux, uz = dirs[0, a], dirs[1, a]
                    f = min(dirs[4, a], dirs[2, a])
                    custom = f + (ASIDE * rules.keep_right * sides[a] if oncoming else 0.0)
                    if custom > judged + 0.01:
                        judged, best_f, best_x, best_z, standing = custom, f, ux, uz, dirs[6, a]
            gap = min(best_f, standing)  # a time gap to
            speed = min(v0, gap / headway)  # where the neighbours are now, moving or not
            last = np.float64(steering[r, 2]) if r < steering.shape[0] else math.inf
            if (speed > last and along >= STREAM and not blocked  # in a queue, speeding up on one's way takes time
                    and px == 0.0 and pz == 0.0 and plan_x * best_x + plan_z * best_z > WALK_ON):
                # the share of each step since the last look: ``every`` steps after a kept one, 1 after one not kept
                share = relax if every == 1 or not kept else 1.0 - (1.0 - relax) ** every
                speed = min(speed, last + (v0 - last) * share)
            step[r, 0], step[r, 2] = np.float32(speed * dt * best_x), np.float32(speed * dt * best_z)
            if r < steering.shape[0]:
                steady = not blocked and px == 0.0 and pz == 0.0  # neither pushed apart nor stepping aside
                steering[r, 0] = np.float32(plan_x * best_x + plan_z * best_z) if steady else 0.0
                steering[r, 1] = np.float32(plan_x * best_z - plan_z * best_x) if steady else 0.0
                steering[r, 2] = np.float32(speed)


@nb.njit(cache=True, inline="always")
def _neighbours_clear(r, x, z, qx, qz, ri, position, step, radius, done, order, starts, gx0, gz0, inv, nz, nx,
                      reach):
    """No neighbour now apart (r_i + r_j or more, to a millionth) comes closer than that to the path
    (x, z)..(qx, qz); pairs that overlap already (spawned in one spot) are free to part any way."""
    i0, i1, j0, j1 = _window(x, z, reach, gx0, gz0, inv, nz, nx)
    span = math.sqrt((qx - x) ** 2 + (qz - z) ** 2)
    beyond = reach + 1e-6 * (abs(x) + abs(z)) + 1e-6  # further now, it cannot come within r_i + r_j of the path
    for i in range(i0, i1 + 1):
        for k in range(starts[i * nx + j0], starts[i * nx + j1 + 1]):  # the row's cells follow on in the list
            o = order[k]
            ox, oz = position[o, 0], position[o, 2]
            if (np.float64(ox) - x) ** 2 + (np.float64(oz) - z) ** 2 > beyond * beyond or o == r:
                continue
            if done[o]:  # already resolved this step: at its new place, computed as locomotion will
                ox, oz = ox + step[o, 0], oz + step[o, 2]
            px, pz = np.float64(ox), np.float64(oz)
            limit = ri + np.float64(radius[o])
            start = (px - x) ** 2 + (pz - z) ** 2
            far = (limit + span) * (1.0 + 1e-6) + 1e-6  # further from the start: further than limit from the
            if start > far * far:  # whole path (the triangle inequality, a margin over the rounding)
                continue
            swept = point_segment_d2(px, pz, x, z, qx, qz)
            if swept < limit * limit * (1.0 - 1e-9):
                if start >= limit * limit * (1.0 - 1e-6):  # apart (to rounding): stay so
                    return False
    return True


@nb.njit(cache=True, inline="always")
def _resolve_one(r, position, step, radius, done, order, starts, gx0, gz0, inv, nz, nx, reach,
                 walls_starts, walls_items, segments, wx0, wz0, winv, wnz, wnx, wreach, listed, cosines, sines):
    """Accept, turn, shorten or cancel the step of row ``r``; returns 1 when cancelled (see :func:`resolve`)."""
    sx, sz = np.float64(step[r, 0]), np.float64(step[r, 2])
    done[r] = 1
    if sx == 0.0 and sz == 0.0:
        return 0
    x32, z32 = position[r, 0], position[r, 2]
    x, z, ri = np.float64(x32), np.float64(z32), np.float64(radius[r])
    tries = 1 + 2 * cosines.shape[0]
    for a in range(2 * tries):
        b = a % tries
        scale = 1.0 if a < tries else 0.5
        c, s = 1.0, 0.0
        if b > 0:  # -angle (to the right) first, then +angle
            c, s = cosines[(b - 1) // 2], sines[(b - 1) // 2] * (-1.0 if b % 2 == 1 else 1.0)
        dx32 = np.float32(scale * (c * sx + s * sz))
        dz32 = np.float32(scale * (-s * sx + c * sz))
        qx, qz = np.float64(x32 + dx32), np.float64(z32 + dz32)  # the float32 sum locomotion stores
        span = abs(qx - x) + abs(qz - z)  # at least the sweep's length
        if not (surely_clear(listed, wx0, wz0, winv, wnz, wnx, wreach, x, z, span, ri)
                or step_clear(walls_starts, walls_items, segments, wx0, wz0, winv, wnz, wnx, wreach, listed, x, z,
                              qx - x, qz - z, ri)):
            continue
        if not _neighbours_clear(r, x, z, qx, qz, ri, position, step, radius, done, order, starts, gx0, gz0, inv, nz,
                                 nx, reach):
            continue
        step[r, 0], step[r, 2] = dx32, dz32
        return 0
    step[r, 0], step[r, 1], step[r, 2] = 0.0, 0.0, 0.0
    return 1


@nb.njit(cache=True)
def tile_bands(starts, nz, nx, cpt, ntz, pieces):
    """The rows of tiles cut into at most ``pieces`` bands of about equal rows of the cell list, for
    :func:`resolve`: (bands + 1,) int64 bounds, band b the rows of tiles bounds[b] .. bounds[b + 1] - 1, each
    beginning on an even row and at least two rows high (so fewer than four rows are one band).

    The k-th cut goes before the first even row ti, at least two rows into the band and leaving two after it,
    whose pair of rows (ti, ti + 1) would carry the rows listed so far past k / ``pieces`` of them all (none for
    an empty crowd: one band). The bands do not change the steps, only how the work is shared.
    """
    n = np.int64(starts[nz * nx])
    out = np.empty(max(pieces, 1) + 1, np.int64)
    out[0], count = 0, 1
    for ti in range(2, ntz - 1, 2):
        listed = np.int64(starts[min((ti + 2) * cpt, nz) * nx])  # the rows listed in the tiles' rows before ti + 2
        if count < pieces and ti - out[count - 1] >= 2 and listed * pieces > count * n:
            out[count], count = ti, count + 1
    out[count] = ntz
    return out[:count + 1]


@nb.njit(cache=True)
def band_visits(bands, ntz):
    """The rows of tiles each band of :func:`tile_bands` resolves, in order: (rows, starts), band b's own rows
    ``rows[starts[b]:starts[b + 1]]`` (each even row, then the odd row before it once both its even rows are
    done; the grid's last row of tiles, when odd, after the even one before it), then for m bands the odd row
    that ends band b and waits for band b + 1 at ``rows[starts[m + b]:starts[m + b + 1]]`` (none for the last)."""
    m = bands.shape[0] - 1
    rows = np.empty(ntz, np.int64)
    starts = np.zeros(2 * m + 1, np.int64)
    k = 0
    for b in range(m):
        lo, hi = bands[b], bands[b + 1]
        for ti in range(lo, hi, 2):
            rows[k] = ti
            k += 1
            if ti - 1 > lo:
                rows[k] = ti - 1
                k += 1
        if hi == ntz and (hi - lo) % 2 == 0:
            rows[k] = hi - 1
            k += 1
        starts[b + 1] = k
    for b in range(m):
        if bands[b + 1] < ntz:
            rows[k] = bands[b + 1] - 1
            k += 1
        starts[m + b + 1] = k
    return rows, starts


@nb.njit(cache=True, inline="always")
def _resolve_tile_row(ti, position, step, radius, done, order, starts, gx0, gz0, inv, nz, nx, cpt, ntx, reach,
                      walls_starts, walls_items, segments, wx0, wz0, winv, wnz, wnx, wreach, listed, cosines, sines,
                      reverse):
    """Resolve the agents of one row of tiles: its tiles of one colour (even columns), then the other's; each
    tile's cells row by row (backwards when ``reverse``). Returns how many steps were cancelled. Inlined into
    :func:`resolve`'s one call (as a plain call it was much slower there)."""
    cancelled = 0
    rows = min(cpt, nz - ti * cpt)
    for parity in range(2):
        for tj in range(parity, ntx, 2):
            j0, j1 = tj * cpt, min(tj * cpt + cpt, nx)  # the tile's cells of a grid row: one run of the cell list
            for a in range(rows):
                i = ti * cpt + (rows - 1 - a if reverse else a)
                lo, hi = starts[i * nx + j0], starts[i * nx + j1]
                for k in range(hi - lo):
                    r = order[hi - 1 - k] if reverse else order[lo + k]
                    cancelled += _resolve_one(r, position, step, radius, done, order, starts, gx0, gz0, inv, nz,
                                              nx, reach, walls_starts, walls_items, segments, wx0, wz0, winv, wnz,
                                              wnx, wreach, listed, cosines, sines)
    return cancelled


@nb.njit(cache=True, parallel=True)
def resolve(position, step, radius, done, cells, tiling, bands, reach, walls, sidestep, reverse):
    """Accept, turn, shorten or cancel each step so no pair overlaps and no disc crosses a wall; returns cancelled.

    Agents are taken one at a time within a tile (its cells row by row,
    each cell's rows in order; all of it backwards when ``reverse``), and
    the tiles in four colours (by the parity of their row and column of
    tiles), one colour after another: the tiles of one colour are a tile
    apart, so their agents cannot interact, and each agent sees every step
    accepted before it. A step is accepted when the disc's sweep is clear
    of the walls (:func:`engine.city.walls.step_clear`; known without the
    sweep where the start's wall cell lists none,
    :func:`engine.city.walls.surely_clear`) and brings no neighbour that
    is apart closer to the path than r_i + r_j, tested on the float32 end
    point locomotion will store;
    else the step turned by each ``sidestep`` angle (right first), then all
    of them at half length, are tried; failing all, it is cancelled.
    ``reach`` must cover r_i + r_max + the longest step + this step (cells
    further away cannot hold a neighbour it could touch). ``cells``: the
    :class:`CellList`; ``tiling``: the :class:`Tiling` of its cells;
    ``walls``: the :class:`engine.city.walls.WallGrid`. done (n,) uint8 is
    scratch.

    The order is the colours', met in one sweep: each of the ``bands``
    (:func:`tile_bands`) runs in parallel down its rows of tiles, an even
    row (its colour-0 tiles, then its colour-1 tiles) and then the odd row
    before it (colour 2, then 3), both even rows beside that being done;
    the odd rows between two bands go last. Between any two adjacent tiles
    that is the colours' order, and tiles at work together are never
    adjacent, so the steps are those of four passes over the city one
    colour at a time, bit for bit, on any bands; but each band reads the
    city once, its rows still in the cache from the row before, where the
    four passes met every agent's neighbours scattered over the whole
    city's memory (``docs/navigation_speed.md``).
    """
    order, starts, gx0, gz0, inv, nz, nx = cells.order, cells.starts, cells.x0, cells.z0, cells.inv, cells.nz, cells.nx
    cpt, ntz, ntx = tiling.cpt, tiling.ntz, tiling.ntx
    walls_starts, walls_items, segments = walls.starts, walls.items, walls.segments
    wx0, wz0, winv, wnz, wnx, wreach = walls.x0, walls.z0, walls.inv, walls.nz, walls.nx, walls.reach
    listed = walls.listed
    cosines, sines = np.cos(sidestep), np.sin(sidestep)
    done[:] = 0
    count = bands.shape[0] - 1
    cancelled = np.zeros(count, np.int64)
    visits, starts_of = band_visits(bands, ntz)
    for last in range(2):  # the bands' own rows, then the odd rows between bands
        for b in nb.prange(count):
            for v in range(starts_of[last * count + b], starts_of[last * count + b + 1]):
                cancelled[b] += _resolve_tile_row(visits[v], position, step, radius, done, order, starts, gx0, gz0,
                                                  inv, nz, nx, cpt, ntx, reach, walls_starts, walls_items, segments,
                                                  wx0, wz0, winv, wnz, wnx, wreach, listed, cosines, sines, reverse)
    return cancelled.sum()
