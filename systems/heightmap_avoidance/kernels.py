"""Numba kernel of wall avoidance (the thesis' turning rule, against the exact walls)."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from engine.city.walls import step_clear


@nb.njit(cache=True, inline="always")
def turn_offset(t, turn_step):
    """The t-th offset tried from the bearing: 0, +d, -d, +2d, -2d, ..."""
    k = (t + 1) // 2
    return k * turn_step if t % 2 == 1 else -k * turn_step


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
    """
    starts, items, segments = walls.starts, walls.items, walls.segments  # apart before the loop (WallGrid)
    wx0, wz0, winv, wnz, wnx, wreach = walls.x0, walls.z0, walls.inv, walls.nz, walls.nx, walls.reach
    for r in nb.prange(position.shape[0]):
        x, z = np.float64(position[r, 0]), np.float64(position[r, 2])
        distance = max(np.float64(speed[r]) * dt, 0.0)
        step[r, 0], step[r, 1], step[r, 2] = 0.0, 0.0, 0.0
        if distance == 0.0:
            continue
        ri = np.float64(radius[r])
        ahead = distance + (look_ahead - 1) * max(distance, probe)
        for sweep in (ahead, distance):
            found = False
            for t in range(turns):
                angle = np.float64(bearing[r]) + turn_offset(t, turn_step)
                sx, sz = math.sin(angle), math.cos(angle)
                if step_clear(starts, items, segments, wx0, wz0, winv, wnz, wnx, wreach, x, z, sweep * sx, sweep * sz,
                              ri):
                    step[r, 0] = np.float32(distance * sx)
                    step[r, 2] = np.float32(distance * sz)
                    found = True
                    break
            if found or ahead == distance:
                break
