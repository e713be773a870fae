"""A template's stride from its keyframes, and how much its feet slide over the ground when it walks.

A walk cycle is animated on the spot: the foot on the ground moves
backwards in the character's frame while the agent moves forwards. The
feet do not slide when the cycle advances by distance at the template's
own stride (metres walked per cycle): the ground foot's backward speed per
unit phase, ``|dz/dphase|``. :func:`measured_cycle_length` measures it
from the keyframes: the lowest vertex of each side (x > 0, x < 0) that is
on the ground (within ``CONTACT`` of the lowest point) in two consecutive
keyframes, its backward travel times the keyframe count, the median over
the cycle.

:func:`foot_slide` measures what a crowd shows: the ground feet's speed
over the ground between two frames, from the agents' positions, headings
and phases (keyframes interpolated linearly in phase), m/s.
"""

from __future__ import annotations

import numpy as np

from engine.character.model import CharacterModel

CONTACT = 0.005  # m: a foot point this close to the lowest point of its keyframe is on the ground


def ground_points(model: CharacterModel) -> np.ndarray:
    """(2,) vertex indices: the lowest vertex of each side (x > 0, then x < 0) over the cycle's keyframes."""
    lowest = model.vertices[:, :, 1].min(axis=0)  # per vertex, its lowest height over the cycle
    out = []
    for side in (model.vertices[0, :, 0] > 0, model.vertices[0, :, 0] < 0):
        candidates = np.flatnonzero(side)
        out.append(int(candidates[np.argmin(lowest[candidates])]) if len(candidates) else 0)
    return np.array(out, np.int64)


def contact_tracks(model: CharacterModel) -> tuple[np.ndarray, np.ndarray]:
    """(K, 2, 3) positions of the two ground points per keyframe, (K, 2) bool whether each is on the ground."""
    points = model.vertices[:, ground_points(model)]  # (K, 2, 3)
    floor = model.vertices[:, :, 1].min(axis=1)[:, None]
    return points, points[:, :, 1] - floor <= CONTACT


def measured_cycle_length(model: CharacterModel) -> float:
    """Metres walked per cycle that keep the ground foot still (see the module docstring); 0 if no foot is on
    the ground in two consecutive keyframes (a template that does not walk)."""
    points, down = contact_tracks(model)
    k = model.keyframes
    travel = []
    for f in range(k):
        g = (f + 1) % k
        for side in (0, 1):
            if down[f, side] and down[g, side]:
                travel.append((points[f, side, 2] - points[g, side, 2]) * k)  # backwards per unit phase
    travel = [t for t in travel if t > 0]
    return float(np.median(travel)) if travel else 0.0


def foot_positions(model: CharacterModel, position: np.ndarray, heading: np.ndarray,
                   phase: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n, 2, 3) float64 world positions of the two ground points of agents at ``position`` (n, 3), ``heading``,
    ``phase`` (n,), keyframes interpolated in phase; (n, 2) bool whether each is on the ground."""
    points, down = contact_tracks(model)
    k = model.keyframes
    f = np.mod(np.asarray(phase, np.float64), 1.0) * k
    lo = np.floor(f).astype(np.int64) % k
    hi = (lo + 1) % k
    w = (f - np.floor(f))[:, None, None]
    local = points[lo] * (1 - w) + points[hi] * w  # (n, 2, 3)
    c, s = np.cos(np.asarray(heading, np.float64)), np.sin(np.asarray(heading, np.float64))
    x = local[..., 0] * c[:, None] + local[..., 2] * s[:, None]  # rotation about +Y by the heading
    z = -local[..., 0] * s[:, None] + local[..., 2] * c[:, None]
    world = np.stack([x, local[..., 1], z], axis=-1) + np.asarray(position, np.float64)[:, None, :]
    return world, down[lo] & down[hi]


def foot_slide(models: list[CharacterModel], template: np.ndarray, before: tuple, after: tuple,
               dt: float) -> np.ndarray:
    """Speeds over the ground (m/s) of every foot on the ground in both frames: ``before`` and ``after`` are
    (position (n, 3), heading (n,), phase (n,)) of the same agents ``dt`` s apart, ``template`` (n,) picks each
    agent's model."""
    out = []
    for t, model in enumerate(models):
        rows = np.flatnonzero(template == t)
        if not len(rows):
            continue
        p0, d0 = foot_positions(model, *(a[rows] for a in before))
        p1, d1 = foot_positions(model, *(a[rows] for a in after))
        speed = np.hypot(p1[..., 0] - p0[..., 0], p1[..., 2] - p0[..., 2]) / dt
        out.append(speed[d0 & d1])
    return np.concatenate(out) if out else np.zeros(0)
