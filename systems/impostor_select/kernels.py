"""Numba kernels of impostor selection: classify (cull, polygon or impostor, eye direction), then group.

Between the two the view layout encodes the eye directions into samples
(``ViewLayout.encode_far``), so a layout brings its own encoder.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

CULLED, IMPOSTOR, POLYGON = -1, 0, 1
OCCLUDED = -2  # inside the frustum, hidden behind the city (the culling system's flag)


class Eye(NamedTuple):
    """The view :func:`classify` selects for: ``eye`` (3,) float64; ``towards`` (3,) float64 the direction
    towards the eye of an orthographic view (zero for a perspective one, where it is eye - agent); ``planes``
    (6, 4) the frustum's planes, camera-relative, inward."""

    eye: np.ndarray
    towards: np.ndarray
    planes: np.ndarray


class SelectRules(NamedTuple):
    """What :func:`classify` decides by: the templates' bounding sphere ``centre_y`` above the feet with
    ``radius`` (m); ``activation`` (m) the polygon distance; ``lod_d2`` and ``mesh_d2`` (increasing squared
    distances, m^2) the impostors' azimuth groups and the polygons' meshes; ``keyframes`` per template and
    ``templates``; ``texel_ratio`` and ``ortho_ratio`` ((templates,) float64) bake texels per screen pixel
    per metre of distance (perspective) and flat (orthographic); ``max_level`` the last texture level;
    ``ring_step`` (rad, > 0: the thesis' elevation-ring rule for the groups instead of distance)."""

    centre_y: float
    radius: float
    activation: float
    lod_d2: np.ndarray
    mesh_d2: np.ndarray
    keyframes: int
    templates: int
    texel_ratio: np.ndarray
    ortho_ratio: np.ndarray
    max_level: int
    ring_step: float



@nb.njit(cache=True, parallel=True)
def classify(position, heading, anim_phase, template, hidden, view, rules, kind, choice, local, far, level):
    """Per agent: frustum cull, then polygon or impostor, keyframe, and the eye direction in the agent frame.

    position (n, 3) float32, heading, anim_phase (n,) float32; ``view`` the
    :class:`Eye`, ``rules`` the :class:`SelectRules` (the names below are
    theirs); kind, choice, local, far and level are written (plain arrays:
    numba's parallel loops lose writes to arrays inside a tuple,
    ``tests/test_named_tuples.py``). The template's
    bounding sphere sits ``centre_y`` above the feet with ``radius``.
    Agents nearer than ``activation`` (eye to sphere centre) are POLYGON,
    the others IMPOSTOR; ``choice`` gets the keyframe: ``template[r] *
    keyframes`` plus the one of the agent's phase (``template`` (n,) int32,
    or empty: template 0; a row outside 0..``templates``-1 counts as 0, so no
    index from a column reaches the records out of range). For impostors,
    ``local`` (n, 3) float32 gets the direction towards the eye in the
    agent's frame and ``far`` (n,) int8 the number of ``lod_d2`` squared
    distances (increasing) it is beyond. ``level`` (n,) int32 gets the
    texture level of an impostor: the nearest power of two to its bake
    texels per screen pixel, ``texel_ratio[t] * distance`` (perspective) or
    ``ortho_ratio[t]`` (orthographic) of its template ``t`` ((templates,)
    float64 each), clamped to 0..``max_level``; a polygon's
    ``level`` is its mesh in the LOD chain: how many of the squared distances
    ``mesh_d2`` (increasing) it is beyond. With ``ring_step`` > 0 (radians
    between elevation rings) the azimuth groups follow the thesis' rule
    instead of distance: an agent seen from elevation ring 0 uses group 0
    only, ring 1 groups 0-1, rings 2-3 groups 0-2, higher rings all (``far``
    3, 2, 1, 0, capped by the layout's levels). ``hidden`` (n,) uint8 (or
    empty: none) flags agents the culling system found occluded: inside the
    frustum they become OCCLUDED.
    """
    eye, ortho_towards, planes = view.eye, view.towards, view.planes
    centre_y, radius, activation, lod_d2, mesh_d2 = rules.centre_y, rules.radius, rules.activation, rules.lod_d2, \
        rules.mesh_d2
    keyframes, templates, texel_ratio, ortho_ratio = rules.keyframes, rules.templates, rules.texel_ratio, \
        rules.ortho_ratio
    max_level, ring_step = rules.max_level, rules.ring_step
    ortho = ortho_towards[0] != 0.0 or ortho_towards[1] != 0.0 or ortho_towards[2] != 0.0
    for r in nb.prange(position.shape[0]):
        x = np.float64(position[r, 0]) - eye[0]
        y = np.float64(position[r, 1]) + centre_y - eye[1]
        z = np.float64(position[r, 2]) - eye[2]
        visible = True
        for p in range(6):
            if planes[p, 0] * x + planes[p, 1] * y + planes[p, 2] * z + planes[p, 3] < -radius:
                visible = False
                break
        if not visible:
            kind[r] = CULLED
            continue
        if r < hidden.shape[0] and hidden[r] != 0:
            kind[r] = OCCLUDED
            continue
        phase = np.float64(anim_phase[r])
        if not (phase >= 0.0 and phase < 1.0):  # NaN or out of range: keyframe 0, never int() of NaN
            phase = 0.0
        t = template[r] if r < template.shape[0] else 0
        if t < 0 or t >= templates:
            t = 0
        choice[r] = t * keyframes + min(int(phase * keyframes), keyframes - 1)
        d2 = x * x + y * y + z * z
        if d2 < activation * activation:
            kind[r] = POLYGON
            mesh = 0
            for k in range(mesh_d2.shape[0]):
                if d2 > mesh_d2[k]:
                    mesh += 1
            level[r] = mesh
            continue
        kind[r] = IMPOSTOR
        if ortho:
            vx, vy, vz = ortho_towards[0], ortho_towards[1], ortho_towards[2]
        else:
            vx, vy, vz = -x, -y, -z  # towards the eye, world frame
        c, s = math.cos(heading[r]), math.sin(heading[r])
        local[r, 0] = vx * c - vz * s  # the same in the agent's frame (rotated by -heading)
        local[r, 1] = vy
        local[r, 2] = vx * s + vz * c
        count = 0
        if ring_step > 0.0:
            horizontal = math.sqrt(local[r, 0] * local[r, 0] + local[r, 2] * local[r, 2])
            ring = int(math.floor(math.atan2(max(vy, 0.0), horizontal) / ring_step + 0.5))
            count = 3 if ring == 0 else (2 if ring == 1 else (1 if ring <= 3 else 0))
            count = min(count, lod_d2.shape[0])
        else:
            for k in range(lod_d2.shape[0]):
                if d2 > lod_d2[k]:
                    count += 1
        far[r] = count
        ratio = ortho_ratio[t] if ortho else texel_ratio[t] * math.sqrt(d2)
        lv = 0
        while ratio >= 1.4142135623730951 and lv < max_level:  # nearest power of two: 2^(k-1/2) .. 2^(k+1/2)
            ratio *= 0.5
            lv += 1
        level[r] = lv


@nb.njit(cache=True)
def group(kind, choice, view, views, record_page, pages, keyframes, impostor_rows, polygon_rows, page_starts,
          frame_starts, level):
    """Records of impostors, then agent rows grouped by atlas page (impostors) and by (mesh level, keyframe)
    (polygons: key ``level * keyframes + keyframe``).

    An impostor's record = keyframe * views + view; a record with no
    pixels (page < 0) makes the agent CULLED. ``choice`` of impostors
    becomes the record. ``page_starts`` (pages + 1,), ``frame_starts``
    (keyframes + 1,) give each group's slice of the row arrays. Returns
    the counts (impostors, polygons).
    """
    page_starts[:] = 0
    frame_starts[:] = 0
    groups = frame_starts.shape[0] - 1
    for r in range(kind.shape[0]):
        if kind[r] == IMPOSTOR:
            record = choice[r] * views + view[r]
            if record_page[record] < 0:
                kind[r] = CULLED
                continue
            choice[r] = record
            page_starts[record_page[record] + 1] += 1
        elif kind[r] == POLYGON:
            frame_starts[level[r] * keyframes + choice[r] + 1] += 1
    for p in range(pages):
        page_starts[p + 1] += page_starts[p]
    for f in range(groups):
        frame_starts[f + 1] += frame_starts[f]
    page_fill = page_starts[:-1].copy()
    frame_fill = frame_starts[:-1].copy()
    for r in range(kind.shape[0]):
        if kind[r] == IMPOSTOR:
            page = record_page[choice[r]]
            impostor_rows[page_fill[page]] = r
            page_fill[page] += 1
        elif kind[r] == POLYGON:
            key = level[r] * keyframes + choice[r]
            polygon_rows[frame_fill[key]] = r
            frame_fill[key] += 1
    return page_starts[pages], frame_starts[groups]


@nb.njit(cache=True)
def order_by_state(rows, choice, level, levels, records, out):
    """``out`` (m,) = impostor agent ``rows`` (m,) ordered by (record, texture level): template, keyframe, view
    (elevation ring, then azimuth) and level, the thesis' state order (a stable counting sort). ``choice`` holds
    each agent's record (< ``records``) and ``level`` its texture level (< ``levels``), as group() left them."""
    counts = np.zeros(records * levels + 1, np.int64)
    for i in range(rows.shape[0]):
        r = rows[i]
        counts[choice[r] * levels + level[r] + 1] += 1
    for k in range(records * levels):
        counts[k + 1] += counts[k]
    for i in range(rows.shape[0]):
        r = rows[i]
        key = choice[r] * levels + level[r]
        out[counts[key]] = r
        counts[key] += 1
