"""Plain reference of the inter-collision grid: a dict grid and brute-force neighbours.

Valid when the grid cell is at least the largest sum of two radii (then
every pair that can collide lies in neighbouring cells, as the kernel
assumes).
"""

from __future__ import annotations

import math

import numpy as np


def processing_order(position, gx0, gz0, tile, ntz, ntx, reverse):
    """Rows in the kernel's order: by tile colour, then tile, then row (backwards within a tile if reverse)."""
    ti = np.clip(((position[:, 2] - gz0) * (1.0 / tile)).astype(np.int64), 0, ntz - 1)
    tj = np.clip(((position[:, 0] - gx0) * (1.0 / tile)).astype(np.int64), 0, ntx - 1)
    key = ((ti % 2) * 2 + tj % 2) * (ntz * ntx) + ti * ntx + tj
    rows = np.arange(len(position))
    return np.lexsort((-rows if reverse else rows, key))


def resolve(position, step, heading, radius, grid_shape, gx0, gz0, gcell, hm, max_step, sidestep, order,
            look_ahead):
    """Agents resolved one by one in ``order``; returns (step (n, 3) float32, heading (n,) float32, cancelled)."""
    step, heading = step.copy(), heading.copy()
    nz, nx = grid_shape
    inv = 1.0 / gcell

    def cell(x, z):
        fi, fj = (z - gz0) * inv, (x - gx0) * inv
        if fi < 0 or fj < 0 or int(fi) >= nz or int(fj) >= nx:
            return None
        return int(fi), int(fj)

    def height(x, z):
        fi, fj = (z - hm.z0) * (1.0 / hm.cell), (x - hm.x0) * (1.0 / hm.cell)
        if fi < 0 or fj < 0 or int(fi) >= hm.shape[0] or int(fj) >= hm.shape[1]:
            return math.inf
        return float(hm.heights[int(fi), int(fj)])

    holder: dict[tuple[int, int], int] = {}
    for r in range(len(position)):
        c = cell(float(position[r, 0]), float(position[r, 2]))
        if c is not None and c not in holder:
            holder[c] = r
    registered = set(holder.values())
    where = {r: np.array([position[r, 0], position[r, 2]], np.float64) for r in registered}
    cancelled = 0
    for r in order:
        sx, sz = float(step[r, 0]), float(step[r, 2])
        if sx == 0.0 and sz == 0.0:
            continue
        x, z = float(position[r, 0]), float(position[r, 2])
        h0 = height(x, z)
        angles = [0.0] + [s * a for a in sidestep for s in (1.0, -1.0)]
        for n, angle in enumerate(angles):
            c, s = math.cos(angle), math.sin(angle)
            dx, dz = c * sx + s * sz, -s * sx + c * sz
            tx, tz = x + dx, z + dz
            if n > 0 and not abs(height(tx, tz) - h0) <= max_step:
                continue
            target = cell(tx, tz)
            if target is None or holder.get(target, r) != r:
                continue
            if look_ahead:
                ahead = cell(tx + dx, tz + dz)
                if ahead is not None and holder.get(ahead, r) != r:
                    continue
            blocked = False
            for o, p in where.items():
                if o == r:
                    continue
                limit = float(radius[r]) + float(radius[o])
                new_d = math.hypot(tx - p[0], tz - p[1])
                if new_d ** 2 < limit ** 2 and new_d ** 2 < (x - p[0]) ** 2 + (z - p[1]) ** 2:
                    blocked = True
            if blocked:
                continue
            step[r, 0], step[r, 2] = np.float32(dx), np.float32(dz)
            if n > 0:
                h = math.atan2(dx, dz)
                heading[r] = np.float32(h + 2 * math.pi if h < 0 else h)
            old = cell(x, z)
            if old is not None and holder.get(old) == r:
                del holder[old]
            holder[target] = r
            where[r] = np.array([x + float(np.float32(dx)), z + float(np.float32(dz))])
            break
        else:
            step[r] = 0.0
            cancelled += 1
    return step, heading, cancelled
