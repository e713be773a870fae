"""Numba kernel of heightmap collision avoidance (the thesis' rule)."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from engine.city.heightmap import height_at


@nb.njit(cache=True, inline="always")
def turn_offset(t, turn_step):
    """The t-th heading offset tried: 0, +d, -d, +2d, -2d, ..."""
    k = (t + 1) // 2
    return k * turn_step if t % 2 == 1 else -k * turn_step


@nb.njit(cache=True, inline="always")
def step_is_free(heights, x0, z0, inv_cell, x, z, h0, angle, distance, probe, look_ahead, max_step):
    """Whether the step of ``distance`` along ``angle``, then ``look_ahead - 1`` probes of ``probe`` m
    each from the previous predicted position, all stay within ``max_step`` of the height before them."""
    sx, sz = math.sin(angle), math.cos(angle)
    px, pz, hp = x, z, h0
    for k in range(look_ahead):
        length = distance if k == 0 else probe
        px += length * sx
        pz += length * sz
        h = height_at(heights, x0, z0, inv_cell, px, pz)
        if not abs(h - hp) <= max_step:  # inf and NaN are refused too
            return False
        hp = h
    return True


@nb.njit(cache=True, parallel=True)
def avoid_heights(position, heading, speed, step, heights, x0, z0, inv_cell, dt, max_step, turn_step,
                  turns, probe_min, look_ahead):
    """Plan each agent's step, turning away from height differences above ``max_step``.

    position (n, 3) float32; heading (n,) float32 (written: the free
    direction found); speed (n,) float32; step (n, 3) float32 (written: the
    planned displacement, zero when boxed in); ``turns`` offsets are tried.
    Returns nothing; an agent with no free direction keeps its heading and
    plans no step.
    """
    for r in nb.prange(position.shape[0]):
        x, z = np.float64(position[r, 0]), np.float64(position[r, 2])
        distance = max(np.float64(speed[r]) * dt, 0.0)
        step[r, 0], step[r, 1], step[r, 2] = 0.0, 0.0, 0.0
        if distance == 0.0:
            continue
        h0 = height_at(heights, x0, z0, inv_cell, x, z)
        probe = max(distance, probe_min)
        for t in range(turns):
            angle = np.float64(heading[r]) + turn_offset(t, turn_step)
            if step_is_free(heights, x0, z0, inv_cell, x, z, h0, angle, distance, probe, look_ahead, max_step):
                if t > 0:
                    wrapped = angle % (2.0 * math.pi)
                    heading[r] = np.float32(wrapped) if np.float32(wrapped) < np.float32(2.0 * math.pi) else 0.0
                step[r, 0] = np.float32(distance * math.sin(angle))
                step[r, 2] = np.float32(distance * math.cos(angle))
                break
