"""Plain numpy reference of the locomotion kernel, for tests."""

from __future__ import annotations

import numpy as np


def walk(position, step, anim_phase, hm, inv_cycle, max_step, template=None):
    """Returns (position, moved, anim_phase, step) as new arrays; ``inv_cycle`` a number, or (T,) per ``template``."""
    position, step = position.copy(), step.copy()
    before = hm.sample(position[:, 0], position[:, 2])
    after = hm.sample(position[:, 0] + step[:, 0], position[:, 2] + step[:, 2])
    with np.errstate(invalid="ignore"):
        refused = ~(np.abs(after - before) <= max_step)
    step[refused, 0] = 0.0
    step[refused, 2] = 0.0
    position[:, 0] += step[:, 0]
    position[:, 2] += step[:, 2]
    fi = (position[:, 2].astype(np.float64) - hm.z0) * (1.0 / hm.cell)
    fj = (position[:, 0].astype(np.float64) - hm.x0) * (1.0 / hm.cell)
    inside = (fi >= 0) & (fj >= 0) & (fi.astype(np.int64) < hm.shape[0]) & (fj.astype(np.int64) < hm.shape[1])
    position[inside, 1] = hm.heights[fi[inside].astype(np.int64), fj[inside].astype(np.int64)]
    moved = np.sqrt(step[:, 0].astype(np.float64) ** 2 + step[:, 2].astype(np.float64) ** 2).astype(np.float32)
    inv = np.atleast_1d(np.asarray(inv_cycle, np.float64))
    t = np.zeros(len(position), np.int64) if template is None else np.asarray(template, np.int64)
    inv = inv[np.where((t >= 0) & (t < len(inv)), t, 0)]
    phase = np.mod(anim_phase.astype(np.float64) + moved * inv, 1.0).astype(np.float32)
    phase[phase >= 1.0] = 0.0
    return position, moved, phase, step
