"""Numba kernel of wall avoidance (the thesis' turning rule, against the exact walls)."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from engine.city.walls import step_clear, surely_clear


@nb.njit(cache=True, inline="always")
def turn_offset(t, turn_step):
    """The t-th offset tried from the bearing: 0, +d, -d, +2d, -2d, ..."""
    k = (t + 1) // 2
    return k * turn_step if t % 2 == 1 else -k * turn_step


BLOCK = 1024  # rows per parallel task, each with its own memo of sines and cosines
MEMO = 64  # memo slots (a power of 2)
MEMO_SCALE = 40.0  # slots per radian of the angle hashed (the bearings of one street differ by little)
MEMO_RANGE = 1e6  # rad: angles beyond it (or NaN) are not hashed (int() of them would be undefined)


@nb.njit(cache=True, inline="always")
def _sin_cos(memo, angle):
    """(sin, cos) of ``angle``, from ``memo`` (MEMO, 3) float64 [angle, sin, cos] when that angle was met before
    in this block (the same input, so the same bits), else computed and remembered in its slot. Zeros are not
    remembered (0.0 == -0.0, but their sines differ in sign)."""
    if not abs(angle) < MEMO_RANGE or angle == 0.0:
        return math.sin(angle), math.cos(angle)
    slot = int(angle * MEMO_SCALE + MEMO_RANGE * MEMO_SCALE) & (MEMO - 1)  # the sum >= 0: int() rounds down
    if memo[slot, 0] == angle:
        return memo[slot, 1], memo[slot, 2]
    sx, sz = math.sin(angle), math.cos(angle)
    memo[slot, 0], memo[slot, 1], memo[slot, 2] = angle, sx, sz
    return sx, sz


@nb.njit(cache=True, parallel=True)
def avoid_walls(position, bearing, speed, radius, step, walls, dt, turn_step, turns, probe, look_ahead):
    """Plan each agent's step, turning away from walls before reaching them.

    position (n, 3) float32; bearing (n,) float32 (the direction wanted,
    not changed: the goals system steers it again each step, so a turn
    kept here would fight it at a wall); speed, radius (n,) float32; step
    (n, 3) float32 (written: the planned displacement, zero when boxed in);
    walls: the :class:`engine.city.walls.WallGrid`.
    Directions ``bearing + turn_offset(t)`` for t < ``turns`` are tried,
    first with the disc swept over the step plus ``look_ahead - 1`` probes
    of ``max(step, probe)`` m, then (none free) over the step alone; the
    step goes along the first free one. An agent with no free direction
    plans no step.

    Most bearings are one of a few values (a flow field's cells point
    along 8 moves, and a street's walkers share them), and the sine and
    cosine were a large part of the cost, so each block of ``BLOCK``
    rows keeps a memo of the angles it met (:func:`_sin_cos`): the same
    values bit for bit, each computed once a block. An agent whose own
    wall cell lists no wall, with the look-ahead sweep short enough to
    need no other cell (:func:`engine.city.walls.surely_clear`: most of a
    street), takes the first direction without the sweep test, which would
    find it clear.
    """
    starts, items, segments = walls.starts, walls.items, walls.segments  # apart before the loop (WallGrid)
    wx0, wz0, winv, wnz, wnx, wreach = walls.x0, walls.z0, walls.inv, walls.nz, walls.nx, walls.reach
    listed = walls.listed
    n = position.shape[0]
    for block in nb.prange((n + BLOCK - 1) // BLOCK):
        memo = np.full((MEMO, 3), np.nan)  # no angle equals NaN: every slot starts empty
        for r in range(block * BLOCK, min(n, (block + 1) * BLOCK)):
            x, z = np.float64(position[r, 0]), np.float64(position[r, 2])
            distance = max(np.float64(speed[r]) * dt, 0.0)
            step[r, 0], step[r, 1], step[r, 2] = 0.0, 0.0, 0.0
            if distance == 0.0:
                continue
            ri = np.float64(radius[r])
            ahead = distance + (look_ahead - 1) * max(distance, probe)
            if surely_clear(listed, wx0, wz0, winv, wnz, wnx, wreach, x, z, ahead, ri):  # the first way is free
                sx, sz = _sin_cos(memo, np.float64(bearing[r]) + turn_offset(0, turn_step))
                step[r, 0] = np.float32(distance * sx)
                step[r, 2] = np.float32(distance * sz)
                continue
            for sweep in (ahead, distance):
                found = False
                for t in range(turns):
                    sx, sz = _sin_cos(memo, np.float64(bearing[r]) + turn_offset(t, turn_step))
                    if step_clear(starts, items, segments, wx0, wz0, winv, wnz, wnx, wreach, listed, x, z,
                                  sweep * sx, sweep * sz, ri):
                        step[r, 0] = np.float32(distance * sx)
                        step[r, 2] = np.float32(distance * sz)
                        found = True
                        break
                if found or ahead == distance:
                    break
