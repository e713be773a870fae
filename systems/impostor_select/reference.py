"""Plain numpy reference of impostor selection, for tests."""

from __future__ import annotations

import numpy as np

from systems.impostor_select.kernels import CULLED, IMPOSTOR, OCCLUDED, POLYGON


def texture_level(d2, ortho, texel_ratio, ortho_ratio, max_level):
    """Texture level (n,) int of impostors at squared distances ``d2``, as :func:`kernels.classify` picks it."""
    ratio = np.full(np.shape(d2), float(ortho_ratio)) if ortho else texel_ratio * np.sqrt(d2)
    with np.errstate(divide="ignore"):
        level = np.floor(np.log2(np.maximum(ratio, 1e-300)) + 0.5)
    return np.clip(level, 0, max_level).astype(np.int64)


def select(position, heading, anim_phase, eye, ortho_towards, planes, centre_y, radius, activation, lod_d2, layout,
           keyframes, record_page, hidden=None, template=None, templates=1):
    """(kind (n,) int8, choice (n,) int32: record or keyframe) as classify + encode_far + group give them;
    ``hidden`` (n,) bool: agents the culler flagged (OCCLUDED where inside the frustum); ``template`` (n,) int:
    each agent's template of ``templates`` (keyframe blocks of ``keyframes``; outside the range: 0)."""
    rel = position.astype(np.float64) - eye
    rel[:, 1] += centre_y
    visible = ((rel @ planes[:, :3].T + planes[:, 3]) >= -radius).all(axis=1)
    phase = anim_phase.astype(np.float64)
    phase = np.where((phase >= 0.0) & (phase < 1.0), phase, 0.0)
    frame = np.minimum((phase * keyframes).astype(np.int64), keyframes - 1)
    if template is not None:
        t = np.asarray(template, np.int64)
        frame = frame + np.where((t >= 0) & (t < templates), t, 0) * keyframes
    d2 = (rel ** 2).sum(axis=1)
    near = d2 < activation ** 2
    c, s = np.cos(heading.astype(np.float64)), np.sin(heading.astype(np.float64))
    v = np.broadcast_to(ortho_towards, rel.shape) if np.any(ortho_towards) else -rel
    local = np.stack([v[:, 0] * c - v[:, 2] * s, v[:, 1], v[:, 0] * s + v[:, 2] * c], axis=1).astype(np.float32)
    far = (d2[:, None] > np.asarray(lod_d2)[None]).sum(axis=1)
    view = np.zeros(len(position), np.int64)
    for level in np.unique(far):
        sel = far == level
        view[sel] = layout.encode(local[sel], lod=layout.lod_of_far(level))
    record = frame * layout.count + view
    kind = np.where(near, POLYGON, np.where(record_page[record] < 0, CULLED, IMPOSTOR)).astype(np.int8)
    if hidden is not None:
        kind[visible & np.asarray(hidden, bool)] = OCCLUDED
    kind[~visible] = CULLED
    choice = np.where(near, frame, record).astype(np.int32)
    return kind, choice
