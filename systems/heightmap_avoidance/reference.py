"""Plain per-agent reference of heightmap avoidance, for tests."""

from __future__ import annotations

import math

import numpy as np


def _height(hm, x, z):
    fi, fj = (z - hm.z0) * (1.0 / hm.cell), (x - hm.x0) * (1.0 / hm.cell)
    i, j = math.floor(fi), math.floor(fj)
    if fi >= 0 and fj >= 0 and i < hm.shape[0] and j < hm.shape[1]:
        return float(hm.heights[i, j])
    return math.inf


def avoid_heights(position, heading, speed, hm, dt, max_step, turn_step, turns, probe_min, look_ahead):
    """Returns (heading (n,) float32, step (n, 3) float32)."""
    heading = heading.copy()
    step = np.zeros((len(position), 3), np.float32)
    for r in range(len(position)):
        x, z = float(position[r, 0]), float(position[r, 2])
        distance = max(float(speed[r]) * dt, 0.0)
        if distance == 0.0:
            continue
        h0 = _height(hm, x, z)
        probe = max(distance, probe_min)
        for t in range(turns):
            k = (t + 1) // 2
            angle = float(heading[r]) + (k * turn_step if t % 2 == 1 else -k * turn_step)
            px, pz, hp, free = x, z, h0, True
            for k in range(look_ahead):
                length = distance if k == 0 else probe
                px, pz = px + length * math.sin(angle), pz + length * math.cos(angle)
                h = _height(hm, px, pz)
                if not abs(h - hp) <= max_step:
                    free = False
                    break
                hp = h
            if free:
                if t > 0:
                    wrapped = np.float32(angle % (2 * math.pi))
                    heading[r] = wrapped if wrapped < np.float32(2 * math.pi) else np.float32(0)
                step[r] = (distance * math.sin(angle), 0.0, distance * math.cos(angle))
                break
    return heading, step
