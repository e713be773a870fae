"""Numba kernel of locomotion: apply the step, stand on the map, advance the walk cycle."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from engine.city.heightmap import height_at


@nb.njit(cache=True, parallel=True)
def walk(position, step, moved, velocity, anim_phase, ground, inv_cycles, template, max_step, dt, smoothing):
    """position += step (in float32), y from the map, moved = |step|, velocity eased towards step / dt,
    phase += moved / cycle.

    position, step (n, 3) float32; moved, anim_phase (n,) float32; velocity
    (n, 2) float32, moved towards step / dt by min(1, dt / ``smoothing``)
    of the difference (an average over about ``smoothing`` s, so an agent
    jostling on the spot reads as standing; unchanged for dt = 0). ``inv_cycles`` (T,)
    float64 is 1 / (metres per animation cycle) of each template, 0 for no
    walk cycle; ``template`` (n,) int32 picks an agent's (empty, or a row
    outside 0..T-1: the first). The walls were tested before (the steps
    are clear of them); the height is the heightmap's where it is within
    ``max_step`` of the agent's (a step or platform climbed), else kept
    (a heightmap cell whose centre lies in a building while the agent
    stands outside it, beside the wall); ``ground`` the map's
    :class:`engine.city.heightmap.HeightGrid`.
    """
    heights, x0, z0, inv_cell = ground.heights, ground.x0, ground.z0, 1.0 / ground.cell
    for r in nb.prange(position.shape[0]):
        dx, dz = step[r, 0], step[r, 2]
        x, z = position[r, 0] + dx, position[r, 2] + dz
        h = height_at(heights, x0, z0, inv_cell, np.float64(x), np.float64(z))
        position[r, 0], position[r, 2] = x, z
        if abs(h - np.float64(position[r, 1])) <= max_step:  # inf and NaN keep the height
            position[r, 1] = h
        d = np.float32(math.sqrt(np.float64(dx) * dx + np.float64(dz) * dz))
        moved[r] = d
        if dt > 0.0:
            w = min(1.0, dt / smoothing)
            vx, vz = np.float64(velocity[r, 0]), np.float64(velocity[r, 1])
            velocity[r, 0] = np.float32(vx + w * (dx / dt - vx))
            velocity[r, 1] = np.float32(vz + w * (dz / dt - vz))
        t = template[r] if r < template.shape[0] else 0
        if t < 0 or t >= inv_cycles.shape[0]:
            t = 0
        p = (np.float64(anim_phase[r]) + d * inv_cycles[t]) % 1.0
        anim_phase[r] = np.float32(p) if np.float32(p) < np.float32(1.0) else np.float32(0.0)
