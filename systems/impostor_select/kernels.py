"""Numba kernels of impostor selection: cull, choose polygon or impostor, pick the sample, compact."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from engine.impostor.layouts import latlong_encode_one, octahedral_encode_one

CULLED, IMPOSTOR, POLYGON = -1, 0, 1


@nb.njit(cache=True, parallel=True)
def select(position, heading, anim_phase, eye, planes, centre_y, radius, activation, lod_d2, layout_kind,
           azimuths, elevations, octa_n, keyframes, views, record_page, kind, choice):
    """Per agent: frustum cull, then polygon keyframe or impostor record.

    position (n, 3) float32, heading, anim_phase (n,) float32; eye (3,)
    float64; planes (6, 4) camera-relative, inward; the template's bounding
    sphere sits ``centre_y`` above the feet with ``radius``. Agents nearer
    than ``activation`` (m, eye to the sphere centre) are POLYGON with
    ``choice`` = keyframe; farther ones are IMPOSTOR with ``choice`` =
    record, their azimuth texture group chosen by ``lod_d2`` (squared
    distances, increasing: beyond lod_d2[k], only groups up to
    len(lod_d2) - 1 - k are used). ``kind`` (n,) int8 gets CULLED, IMPOSTOR
    or POLYGON; a record with no pixels is CULLED.
    """
    levels = lod_d2.shape[0] + 1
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
        frame = int(np.float64(anim_phase[r]) * keyframes) % keyframes
        d2 = x * x + y * y + z * z
        if d2 < activation * activation:
            kind[r] = POLYGON
            choice[r] = frame
            continue
        c, s = math.cos(heading[r]), math.sin(heading[r])
        vx, vy, vz = -x, -y, -z  # towards the eye, world frame
        lx, lz = vx * c - vz * s, vx * s + vz * c  # the same in the agent's frame (rotated by -heading)
        far = 0
        for k in range(lod_d2.shape[0]):
            if d2 > lod_d2[k]:
                far += 1
        level = levels - 1 - far
        if layout_kind == 0:
            view = latlong_encode_one(lx, vy, lz, azimuths, elevations, 2 ** (levels - 1 - level))
        else:
            view = octahedral_encode_one(lx, vy, lz, octa_n)
        record = frame * views + view
        if record_page[record] < 0:
            kind[r] = CULLED
        else:
            kind[r] = IMPOSTOR
            choice[r] = record


@nb.njit(cache=True)
def compact(kind, choice, position, heading, palette, eye, record_page, pages, keyframes, impostors, polygons,
            page_starts, frame_starts):
    """Pack visible agents into instance rows grouped by atlas page (impostors) and keyframe (polygons).

    Instance row (8 float32): camera-relative x, y, z, heading, record or
    keyframe, palette, 0, 0. ``page_starts`` (pages + 1,) and
    ``frame_starts`` (keyframes + 1,) give each group's rows. Returns the
    counts (impostors, polygons).
    """
    page_starts[:] = 0
    frame_starts[:] = 0
    for r in range(kind.shape[0]):
        if kind[r] == IMPOSTOR:
            page_starts[record_page[choice[r]] + 1] += 1
        elif kind[r] == POLYGON:
            frame_starts[choice[r] + 1] += 1
    for p in range(pages):
        page_starts[p + 1] += page_starts[p]
    for f in range(keyframes):
        frame_starts[f + 1] += frame_starts[f]
    page_fill = page_starts[:-1].copy()
    frame_fill = frame_starts[:-1].copy()
    for r in range(kind.shape[0]):
        if kind[r] == IMPOSTOR:
            slot = page_fill[record_page[choice[r]]]
            page_fill[record_page[choice[r]]] += 1
            out = impostors
        elif kind[r] == POLYGON:
            slot = frame_fill[choice[r]]
            frame_fill[choice[r]] += 1
            out = polygons
        else:
            continue
        out[slot, 0] = np.float32(np.float64(position[r, 0]) - eye[0])
        out[slot, 1] = np.float32(np.float64(position[r, 1]) - eye[1])
        out[slot, 2] = np.float32(np.float64(position[r, 2]) - eye[2])
        out[slot, 3] = heading[r]
        out[slot, 4] = np.float32(choice[r])
        out[slot, 5] = np.float32(palette[r])
        out[slot, 6] = 0.0
        out[slot, 7] = 0.0
    return page_starts[pages], frame_starts[keyframes]
