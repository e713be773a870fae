"""Plain numpy reference of the locomotion kernel, for tests."""

from __future__ import annotations

import numpy as np


def walk(position, step, anim_phase, hm, inv_cycle, max_step, dt, velocity, smoothing, template=None):
    """Returns (position, moved, velocity, anim_phase) as new arrays; ``inv_cycle`` a number, or (T,) per
    ``template``."""
    position = position.copy()
    position[:, 0] += step[:, 0]
    position[:, 2] += step[:, 2]
    after = hm.sample(position[:, 0], position[:, 2])
    with np.errstate(invalid="ignore"):
        climbed = np.abs(after - position[:, 1].astype(np.float64)) <= max_step
    position[climbed, 1] = after[climbed]
    moved = np.sqrt(step[:, 0].astype(np.float64) ** 2 + step[:, 2].astype(np.float64) ** 2).astype(np.float32)
    velocity = velocity.astype(np.float64)
    if dt > 0:
        velocity += min(1.0, dt / smoothing) * (step[:, [0, 2]].astype(np.float64) / dt - velocity)
    velocity = velocity.astype(np.float32)
    inv = np.atleast_1d(np.asarray(inv_cycle, np.float64))
    t = np.zeros(len(position), np.int64) if template is None else np.asarray(template, np.int64)
    inv = inv[np.where((t >= 0) & (t < len(inv)), t, 0)]
    phase = np.mod(anim_phase.astype(np.float64) + moved * inv, 1.0).astype(np.float32)
    phase[phase >= 1.0] = 0.0
    return position, moved, velocity, phase
