"""Numba kernel of the fake ground shadows: the direction towards the sun in each agent's frame, and its keyframe."""

from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True, parallel=True)
def sun_in_agent_frame(rows, heading, anim_phase, sun, keyframes, local, keyframe):
    """For agent rows (m,) int32 (checked by the caller): ``local`` (m, 3) float32 the unit direction towards the
    sun turned by -heading (the impostor selection's rule for the eye), ``keyframe`` (m,) int32 from the phase
    (NaN or out of range: keyframe 0)."""
    for k in nb.prange(rows.shape[0]):
        r = rows[k]
        c, s = math.cos(heading[r]), math.sin(heading[r])
        local[k, 0] = sun[0] * c - sun[2] * s
        local[k, 1] = sun[1]
        local[k, 2] = sun[0] * s + sun[2] * c
        phase = np.float64(anim_phase[r])
        if not (phase >= 0.0 and phase < 1.0):
            phase = 0.0
        keyframe[k] = min(int(phase * keyframes), keyframes - 1)
