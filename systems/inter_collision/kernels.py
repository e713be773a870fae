"""Numba kernel of the inter-collision grid."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from engine.city.heightmap import clamped_index, height_at


@nb.njit(cache=True, inline="always")
def _cell(gx0, gz0, inv, nz, nx, x, z):
    fi, fj = (z - gz0) * inv, (x - gx0) * inv
    if not (fi >= 0.0 and fj >= 0.0 and fi < nz and fj < nx):  # compared as floats: int() of inf or 1e19 overflows
        return -1, -1
    return int(fi), int(fj)


@nb.njit(cache=True)
def register(position, grid, held, gx0, gz0, inv, inv_tile, ntz, ntx, order, starts):
    """Put each agent's row in its cell and sort the rows by (tile colour, tile), in one pass.

    Grid: the lowest row wins a shared cell. ``held`` (capacity,) int64
    lists the flat cells written since the last call (-1: none); they are
    cleared first, so the grid is never swept whole; on return ``held[r]``
    is the cell row ``r`` holds. Order: colour = (ti % 2) * 2 + tj % 2 of
    the tile (ti, tj) of ``1 / inv_tile`` metres; tiles of one colour are a
    whole tile apart and can be resolved in parallel. Writes ``order`` (n,)
    and ``starts`` (4 * ntz * ntx + 1,): the rows of key k are
    ``order[starts[k]:starts[k + 1]]``.
    """
    nz, nx = grid.shape
    for k in range(held.shape[0]):
        if held[k] >= 0:
            grid.flat[held[k]] = -1
            held[k] = -1
    tiles = ntz * ntx
    n = position.shape[0]
    keys = np.empty(n, np.int64)
    starts[:] = 0
    for r in range(n):
        x, z = position[r, 0], position[r, 2]
        i, j = _cell(gx0, gz0, inv, nz, nx, x, z)
        if i >= 0 and grid[i, j] == -1:
            grid[i, j] = r
            held[r] = i * nx + j
        ti = clamped_index((z - gz0) * inv_tile, ntz)
        tj = clamped_index((x - gx0) * inv_tile, ntx)
        keys[r] = ((ti % 2) * 2 + tj % 2) * tiles + ti * ntx + tj
        starts[keys[r] + 1] += 1
    for k in range(1, starts.shape[0]):
        starts[k] += starts[k - 1]
    fill = starts[:-1].copy()
    for r in range(n):
        order[fill[keys[r]]] = r
        fill[keys[r]] += 1


@nb.njit(cache=True, inline="always")
def _resolve_one(r, position, step, heading, radius, grid, held, done, gx0, gz0, inv, heights, x0, z0, inv_cell,
                 max_step, cosines, sines, look_ahead):
    """Accept, turn or cancel the step of row ``r``; returns 1 when cancelled (see :func:`resolve`)."""
    nz, nx = grid.shape
    sx, sz = np.float64(step[r, 0]), np.float64(step[r, 2])
    if sx == 0.0 and sz == 0.0:
        done[r] = 1
        return 0
    x, z = np.float64(position[r, 0]), np.float64(position[r, 2])
    oi, oj = _cell(gx0, gz0, inv, nz, nx, x, z)
    h0 = height_at(heights, x0, z0, inv_cell, x, z)
    for a in range(1 + 2 * cosines.shape[0]):
        c, s = 1.0, 0.0
        if a > 0:
            c, s = cosines[(a - 1) // 2], sines[(a - 1) // 2] * (1.0 if a % 2 == 1 else -1.0)
        dx, dz = c * sx + s * sz, -s * sx + c * sz  # rotation about +Y by +-sidestep
        tx, tz = x + dx, z + dz
        if a > 0 and not abs(height_at(heights, x0, z0, inv_cell, tx, tz) - h0) <= max_step:
            continue
        ti, tj = _cell(gx0, gz0, inv, nz, nx, tx, tz)
        if ti < 0:
            continue
        holder = grid[ti, tj]
        if holder != -1 and holder != r:
            continue
        if look_ahead:
            li, lj = _cell(gx0, gz0, inv, nz, nx, tx + dx, tz + dz)
            if li >= 0 and grid[li, lj] != -1 and grid[li, lj] != r:
                continue
        free = True
        for di in range(-1, 2):
            if not free:
                break
            for dj in range(-1, 2):
                a_i, a_j = ti + di, tj + dj
                if a_i < 0 or a_i >= nz or a_j < 0 or a_j >= nx:
                    continue
                o = grid[a_i, a_j]
                if o == -1 or o == r:
                    continue
                ox, oz = np.float64(position[o, 0]), np.float64(position[o, 2])
                if done[o]:  # already resolved this step: at its new place
                    ox += step[o, 0]
                    oz += step[o, 2]
                limit = np.float64(radius[r]) + np.float64(radius[o])
                new_d2 = (tx - ox) ** 2 + (tz - oz) ** 2
                if new_d2 < limit * limit and new_d2 < (x - ox) ** 2 + (z - oz) ** 2:
                    free = False
                    break
        if not free:
            continue
        step[r, 0], step[r, 2] = np.float32(dx), np.float32(dz)
        if a > 0:
            h = math.atan2(dx, dz)
            heading[r] = np.float32(h + 2.0 * math.pi if h < 0.0 else h)
        if oi >= 0 and grid[oi, oj] == r:
            grid[oi, oj] = -1
        grid[ti, tj] = r
        held[r] = ti * nx + tj
        done[r] = 1
        return 0
    step[r, 0], step[r, 1], step[r, 2] = 0.0, 0.0, 0.0
    done[r] = 1
    return 1


@nb.njit(cache=True, parallel=True)
def resolve(position, step, heading, radius, grid, held, order, starts, done, gx0, gz0, inv, heights, x0, z0,
            inv_cell, max_step, sidestep, reverse, look_ahead):
    """Accept, turn or cancel each planned step so agents do not collide; returns the cancelled count.

    Agents are taken one at a time within a tile (in ``order``, from
    :func:`register`; backwards when ``reverse``), tiles of one colour
    in parallel, the four colours one after another, so an accepted step is
    seen by every agent resolved after it. A step is accepted when its
    target cell (and with ``look_ahead`` the cell one step further) is free
    or the agent's own, and it brings the agent no closer to any neighbour
    already nearer than the sum of their radii. Otherwise the step rotated
    by each of ``sidestep`` (rad; +a then -a, each also checked on the
    heightmap) is tried; failing all, it is cancelled. ``grid`` and
    ``held`` must hold :func:`register`'s result and are kept up to date;
    ``done`` (n,) uint8 is scratch.
    """
    cosines, sines = np.cos(sidestep), np.sin(sidestep)
    done[:] = 0
    tiles = (starts.shape[0] - 1) // 4
    cancelled = np.zeros(tiles, np.int64)
    for colour in range(4):
        for t in nb.prange(tiles):
            lo, hi = starts[colour * tiles + t], starts[colour * tiles + t + 1]
            for k in range(hi - lo):
                r = order[hi - 1 - k] if reverse else order[lo + k]
                cancelled[t] += _resolve_one(r, position, step, heading, radius, grid, held, done, gx0, gz0, inv,
                                             heights, x0, z0, inv_cell, max_step, cosines, sines, look_ahead)
    return cancelled.sum()
