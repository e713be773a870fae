"""Numba kernels of the point-light gather: lights binned in an XZ grid by range, then summed per agent.

The lights come binned (``engine/render/light_grid.py``);
``gather_lights`` evaluates, per agent (in parallel), the lights of its cell
that reach it plus the ones of infinite range, as in the thesis' approximate
lighting: ``sum_i att_i (ambient_i + diffuse_i)`` (the colours are folded
into the rows, see ``PointLights.packed``), and the dominant direction of
the diffuse part with its colour for per-pixel lighting (see gather_lights).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from engine.render.light_code import encode_octahedral, encode_rgb9e5

LUMA = (0.2126, 0.7152, 0.0722)
NEAR = 0.1  # m: a light nearer the centre than this adds its direction in proportion (none at distance 0)


@nb.njit(cache=True, parallel=True, fastmath=True)
def gather_lights(position, lift, bins, lamps, key_direction, key_colour, code):
    """Per agent: lamps (n, 3), key_direction (n, 3) and key_colour (n, 3), all float32, written, and the three
    packed for the draw into code (n, 3) int32 (engine/render/light_code.py).

    position : (n, 3) float32 feet; lights are evaluated ``lift`` m above
    them (the template's centre). bins : the
    :class:`engine.render.light_grid.BinnedLights`, whose light rows (see
    PointLights.packed) are relative to its ``origin``, which is subtracted
    from the agents' in float64 too, so the float32 maths is exact enough
    far from the world origin; its ``unbounded`` rows of infinite range are
    summed for everyone.

    The key light is the dominant direction of the diffuse light: ``v = sum
    att_i lum(diffuse_i) offset_i / max(d_i, NEAR)`` (the unit direction,
    faded to nothing for a light at the centre, where it has none); key_direction = v / |v| and key_colour =
    f * sum att_i diffuse_i with f = |v| / sum att_i lum(diffuse_i) in [0, 1]
    (1 when one light, or lights from one side, dominate; 0 when they balance
    out). Unlike "the strongest light" it moves continuously as an agent
    walks between two lamps, and it keeps the loop free of an arg-max, so it
    vectorises.
    """
    origin, packed, starts, binned, unbounded = bins.origin, bins.packed, bins.starts, bins.binned, bins.unbounded
    x0, z0, cell, nx, nz = bins.x0, bins.z0, bins.cell, bins.nx, bins.nz
    l0, l1, l2 = np.float32(LUMA[0]), np.float32(LUMA[1]), np.float32(LUMA[2])
    tiny, near = np.float32(1e-12), np.float32(NEAR)
    for a in nb.prange(position.shape[0]):
        px = np.float32(np.float64(position[a, 0]) - origin[0])
        py = np.float32(np.float64(position[a, 1]) + lift - origin[1])
        pz = np.float32(np.float64(position[a, 2]) - origin[2])
        fj, fi = (np.float64(px) - x0) / cell, (np.float64(pz) - z0) / cell
        lo = hi = 0
        if fj >= 0.0 and fi >= 0.0 and fj < nx and fi < nz:
            c = int(fi) * nx + int(fj)
            lo, hi = starts[c], starts[c + 1]
        ar = ag = ab = dr = dg = db = vx = vy = vz = np.float32(0.0)
        for q in range(hi - lo + unbounded.shape[0]):
            k = binned[lo + q] if q < hi - lo else unbounded[q - (hi - lo)]
            dx, dy, dz = packed[k, 0] - px, packed[k, 1] - py, packed[k, 2] - pz
            d2 = dx * dx + dy * dy + dz * dz
            d = math.sqrt(d2)
            att = np.float32(1.0) / (packed[k, 7] + packed[k, 11] * d + packed[k, 12] * d2)
            r = packed[k, 3]
            att = att if d2 < r * r else np.float32(0.0)
            ar += att * packed[k, 4]
            ag += att * packed[k, 5]
            ab += att * packed[k, 6]
            wr, wg, wb = att * packed[k, 8], att * packed[k, 9], att * packed[k, 10]
            dr += wr
            dg += wg
            db += wb
            w = (l0 * wr + l1 * wg + l2 * wb) / max(d, near)  # continuous: a light at the centre adds none
            vx += w * dx
            vy += w * dy
            vz += w * dz
        lamps[a, 0], lamps[a, 1], lamps[a, 2] = ar + dr, ag + dg, ab + db
        length = math.sqrt(vx * vx + vy * vy + vz * vz)
        total = l0 * dr + l1 * dg + l2 * db
        if length > tiny and total > tiny:
            f = min(length / total, np.float32(1.0))
            key_direction[a, 0], key_direction[a, 1], key_direction[a, 2] = vx / length, vy / length, vz / length
            key_colour[a, 0], key_colour[a, 1], key_colour[a, 2] = f * dr, f * dg, f * db
        else:  # no light, or lights that balance (or one at the centre): no direction, straight up, flat
            key_direction[a, 0], key_direction[a, 1], key_direction[a, 2] = 0.0, 1.0, 0.0
            key_colour[a, 0], key_colour[a, 1], key_colour[a, 2] = 0.0, 0.0, 0.0
        code[a, 0] = encode_rgb9e5(np.float64(lamps[a, 0]), np.float64(lamps[a, 1]), np.float64(lamps[a, 2]))
        code[a, 1] = encode_rgb9e5(np.float64(key_colour[a, 0]), np.float64(key_colour[a, 1]),
                                   np.float64(key_colour[a, 2]))
        code[a, 2] = encode_octahedral(np.float64(key_direction[a, 0]), np.float64(key_direction[a, 1]),
                                       np.float64(key_direction[a, 2]))
