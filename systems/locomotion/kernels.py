"""Numba kernel of locomotion: apply the step, stand on the map, advance the walk cycle."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from engine.city.heightmap import height_at


@nb.njit(cache=True, parallel=True)
def walk(position, step, moved, anim_phase, heights, x0, z0, inv_cell, inv_cycles, template, max_step):
    """position += step, y from the map, moved = |step|, phase += moved / cycle (mod 1).

    position, step (n, 3) float32; moved, anim_phase (n,) float32.
    ``inv_cycles`` (T,) float64 is 1 / (metres per animation cycle) of each
    template, 0 for no walk cycle; ``template`` (n,) int32 picks an agent's
    (empty, or a row outside 0..T-1: the first).
    A step whose float32 end lands more than ``max_step`` above or below
    the start (rounding can move a point planned in float64 across a cell
    edge) is cancelled, so no agent ever ends inside a building.
    """
    for r in nb.prange(position.shape[0]):
        dx, dz = step[r, 0], step[r, 2]
        x, z = position[r, 0] + dx, position[r, 2] + dz
        h0 = height_at(heights, x0, z0, inv_cell, np.float64(position[r, 0]), np.float64(position[r, 2]))
        h = height_at(heights, x0, z0, inv_cell, np.float64(x), np.float64(z))
        if not abs(h - h0) <= max_step:
            dx, dz = np.float32(0.0), np.float32(0.0)
            step[r, 0], step[r, 2] = dx, dz
            x, z, h = position[r, 0], position[r, 2], h0
        position[r, 0], position[r, 2] = x, z
        if math.isfinite(h):
            position[r, 1] = h
        d = np.float32(math.sqrt(np.float64(dx) * dx + np.float64(dz) * dz))
        moved[r] = d
        t = template[r] if r < template.shape[0] else 0
        if t < 0 or t >= inv_cycles.shape[0]:
            t = 0
        p = (np.float64(anim_phase[r]) + d * inv_cycles[t]) % 1.0
        anim_phase[r] = np.float32(p) if np.float32(p) < np.float32(1.0) else np.float32(0.0)
