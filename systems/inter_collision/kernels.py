"""Numba kernel of the inter-collision grid."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from engine.city.heightmap import height_at


@nb.njit(cache=True, inline="always")
def _cell(gx0, gz0, inv, nz, nx, x, z):
    fi, fj = (z - gz0) * inv, (x - gx0) * inv
    if not (fi >= 0.0 and fj >= 0.0):
        return -1, -1
    i, j = int(fi), int(fj)
    if i >= nz or j >= nx:
        return -1, -1
    return i, j


@nb.njit(cache=True)
def register(position, grid, held, gx0, gz0, inv):
    """Put each agent's row in the cell it stands in; the lowest row wins a shared cell.

    ``held`` (capacity,) int64 lists the flat cells written since the last
    call (-1: none); they are cleared first, so the grid is never swept
    whole. On return ``held[r]`` is the cell row ``r`` holds.
    """
    nz, nx = grid.shape
    for k in range(held.shape[0]):
        if held[k] >= 0:
            grid.flat[held[k]] = -1
            held[k] = -1
    for r in range(position.shape[0]):
        i, j = _cell(gx0, gz0, inv, nz, nx, position[r, 0], position[r, 2])
        if i >= 0 and grid[i, j] == -1:
            grid[i, j] = r
            held[r] = i * nx + j


@nb.njit(cache=True)
def resolve(position, step, heading, radius, grid, held, gx0, gz0, inv, heights, x0, z0, inv_cell, max_step,
            sidestep, reverse, look_ahead):
    """Accept, turn or cancel each planned step so agents do not collide; returns the cancelled count.

    Agents are taken one at a time (row order, or reversed when ``reverse``),
    so an earlier agent's accepted step is seen by later ones. A step is
    accepted when its target cell (and with ``look_ahead`` the cell one step
    further) is free or the agent's own, and it brings the agent no closer
    to any neighbour already nearer than the sum of their radii. Otherwise
    the step rotated by each of ``sidestep`` (rad; tried +a then -a, each
    also checked on the heightmap) is tried; failing all, the step is
    cancelled. ``grid`` and ``held`` must hold :func:`register`'s result;
    ``held`` is kept up to date.
    """
    n = position.shape[0]
    nz, nx = grid.shape
    cancelled = 0
    cosines, sines = np.cos(sidestep), np.sin(sidestep)
    for k in range(n):
        r = n - 1 - k if reverse else k
        sx, sz = np.float64(step[r, 0]), np.float64(step[r, 2])
        if sx == 0.0 and sz == 0.0:
            continue
        x, z = np.float64(position[r, 0]), np.float64(position[r, 2])
        oi, oj = _cell(gx0, gz0, inv, nz, nx, x, z)
        h0 = height_at(heights, x0, z0, inv_cell, x, z)
        accepted = False
        for a in range(1 + 2 * sidestep.shape[0]):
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
                    if (o > r) == reverse:  # already taken this sweep: at its new place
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
            accepted = True
            break
        if not accepted:
            step[r, 0], step[r, 1], step[r, 2] = 0.0, 0.0, 0.0
            cancelled += 1
    return cancelled
