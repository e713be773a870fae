"""Plain references of the inter-collision kernels: brute-force neighbours, shapely walls, no cell list.

Valid where the kernels' bounds do not bite: every agent closer than the
wall grid's reach to the walls it meets.
"""

from __future__ import annotations

import math

import numpy as np
import shapely

from systems.inter_collision.kernels import ASIDE, DEEP, ONCOMING, STREAM, WALK_ON


def contact_distance(d, u, w, limit, v0, horizon):
    """How far one walks along u at v0 before a neighbour at d moving at w is within ``limit``."""
    r = np.asarray(w, np.float64) - v0 * np.asarray(u, np.float64)
    c = float(np.dot(d, d)) - limit * limit
    b = float(np.dot(d, r))
    if c <= 0.0:
        return 0.0 if b < 0.0 else horizon
    a = float(np.dot(r, r))
    if b >= 0.0 or a <= 0.0 or b * b - a * c < 0.0:
        return horizon
    return min(v0 * (-b - math.sqrt(b * b - a * c)) / a, horizon)


def wall_contact(walls, p, u, radius, horizon):
    """How far a disc at p moves along u before touching a wall (shapely: bisection on the distance)."""
    def clear(t):
        return shapely.distance(shapely.Point(*(p + t * u)), walls) >= radius

    if shapely.distance(shapely.Point(*p), walls) < radius:
        return 0.0 if not clear(1e-6) or shapely.distance(shapely.Point(*(p + 1e-6 * u)), walls) < \
            shapely.distance(shapely.Point(*p), walls) else horizon
    if clear(horizon) and shapely.distance(shapely.LineString([p, p + horizon * u]), walls) >= radius:
        return horizon
    lo, hi = 0.0, horizon  # the first touch: the path up to lo is clear, up to hi is not
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        if shapely.distance(shapely.LineString([p, p + mid * u]), walls) >= radius:
            lo = mid
        else:
            hi = mid
    return lo


def steer(position, velocity, step, radius, goal, field, segments, dt, settings, angles, sides, wall_sight,
          free_time, steering=None, ids=None, every=1, phase=0, max_neighbours=None,
          relax=1.0):
    """The steering of :func:`systems.inter_collision.kernels.steer`, agent by agent; returns the new step and
    the new ``steering`` (n, 3) (the kept choices; ``steering`` None: none kept before).

    People look ahead: a neighbour more than ``settings.look_behind``
    behind along the planned direction, and not overlapping, is not seen.
    ``max_neighbours`` (None: no cap): only the nearest that many of all
    seen (by |d|^2 - l^2) are weighed. ``relax``: the share of the way from the last speed
    (``steering``'s third column) to v0 one step may speed up by (walking
    on, within ``WALK_ON`` of the plan, not pushed apart, in a queue:
    ``STREAM`` more of the neighbours read within 1 m moving along the plan
    than against it); compounded over ``every`` steps, 1 - (1 - relax)^every,
    after a kept look. An agent that sees anyone coming at it faster than
    ``ONCOMING`` along its plan scores a turn of ``angle`` (> 0 right)
    ``settings.keep_right`` x angle x the distance it gets along it better,
    and when blocked judges a side turned by ``angle`` ``ASIDE`` x
    keep_right x angle m freer than it is.
    """
    walls = shapely.multilinestrings([[(a, b), (c, d)] for a, b, c, d in segments])
    pos = position[:, [0, 2]].astype(np.float64)
    vel = velocity.astype(np.float64)
    out = step.copy()
    kept = np.zeros((len(pos), 3), np.float32) if steering is None else steering
    chosen = kept.copy()
    sight, passing = settings.sight, settings.passing
    for r in range(len(pos)):
        s = step[r, [0, 2]].astype(np.float64)
        length = float(np.hypot(*s))
        if length == 0.0:
            continue
        e, v0, ri = s / length, length / dt, float(radius[r])
        c, sn, last = (float(v) for v in kept[r])
        if every > 1 and (c != 0.0 or sn != 0.0) and (ids[r] + phase) % every != 0:
            u = e * c + np.array([-e[1], e[0]]) * sn
            speed = min(v0, last)
            out[r, 0], out[r, 2] = np.float32(speed * dt * u[0]), np.float32(speed * dt * u[1])
            continue
        plan = e
        push = np.zeros(2)
        around = []  # (gap, d, w, limit, within 1 m: +1 going my way, -1 against)
        oncoming = False  # anyone seen coming at me faster than ONCOMING: keep right
        for o in range(len(pos)):
            if o == r:
                continue
            d = pos[o] - pos[r]
            limit = ri + float(radius[o])
            dist = float(np.hypot(*d))
            if dist > sight + limit:
                continue
            if dist >= limit and np.dot(d, e) < -settings.look_behind:
                continue
            if dist < limit:
                push -= settings.repulsion * (limit - dist) / limit * d / dist
                if dist < DEEP * limit:
                    continue  # deeply overlapping ones only push (those overlapping less are weighed too)
            gap = dist * dist - limit * limit
            along = float(np.sign(np.dot(vel[o], e))) if dist * dist < 1.0 else 0.0
            oncoming = oncoming or np.dot(vel[o], e) < -ONCOMING
            if np.dot(vel[o], e) < 0.0:
                shift = passing * min(max(dist / limit - 1.0, 0.0), 1.0) * limit
                d = d + shift * np.array([e[1], -e[0]])
            around.append((gap, d, vel[o], limit, along))
        stream = sum(a[4] for a in around)
        if max_neighbours is not None:
            around = sorted(around, key=lambda a: a[0])[:max_neighbours]
        near = [(d, w, limit) for _, d, w, limit, _ in around]
        if push.any():
            e = e + push
            e = e / np.hypot(*e)

        def standing(u):  # the free distance along u among the neighbours as they stand now
            return min([sight] + [contact_distance(d, u, np.zeros(2), limit, 1.0, sight) for d, _, limit in near])

        here = field(goal[r], *pos[r])
        best = (math.inf, 0.0, e)
        for k, angle in enumerate(angles):
            u = e * math.cos(angle) + np.array([-e[1], e[0]]) * math.sin(angle)
            f = wall_contact(walls, pos[r], u, ri, wall_sight)
            f = sight if f >= wall_sight else f
            for d, w, limit in near:
                f = min(f, contact_distance(d, u, w, limit, v0, sight))
            ahead = min(f, standing(u) * free_time / settings.headway)  # as far as the time gap lets me walk
            if k == 0 and ahead >= min(sight, v0 * free_time) and not push.any():
                best = (0.0, f, u)
                break
            there = field(goal[r], *(pos[r] + ahead * u))
            turn = 0.05 * abs(angle) - (settings.keep_right * angle if oncoming else 0.0)
            score = there - here + turn * ahead if math.isfinite(there) else math.inf
            if score < best[0]:
                best = (score, f, u)
        _, f, u = best
        blocked = f < 0.05 * sight
        if blocked:
            v0 *= 0.5
            judged = f
            for angle in sides:
                w_ = e * math.cos(angle) + np.array([-e[1], e[0]]) * math.sin(angle)
                g = wall_contact(walls, pos[r], w_, ri, wall_sight)
                for d, w, limit in near:
                    g = min(g, contact_distance(d, w_, w, limit, v0, sight))
                custom = g + (ASIDE * settings.keep_right * angle if oncoming else 0.0)  # right judged freer
                if custom > judged + 0.01:
                    judged, f, u = custom, g, w_
        gap = min(f, standing(u))
        speed = min(v0, gap / settings.headway)
        if (steering is not None and not blocked and not push.any() and speed > last and stream >= STREAM
                and plan @ u > WALK_ON):
            share = relax if every == 1 or (c == 0.0 and sn == 0.0) else 1.0 - (1.0 - relax) ** every
            speed = min(speed, last + (v0 - last) * share)
        out[r, 0], out[r, 2] = np.float32(speed * dt * u[0]), np.float32(speed * dt * u[1])
        steady = not blocked and not push.any()
        chosen[r] = (plan @ u, plan[0] * u[1] - plan[1] * u[0], speed) if steady else (0.0, 0.0, speed)
    return out, chosen


def resolve(position, step, radius, segments, sidestep, order):
    """Agents resolved one by one in ``order`` against all others and shapely walls; returns (step, cancelled)."""
    walls = shapely.multilinestrings([[(a, b), (c, d)] for a, b, c, d in segments])
    step = step.copy()
    where = position[:, [0, 2]].copy()  # float32: where each agent stands (moved ones: where they stepped)
    cancelled = 0
    for r in order:
        s = step[r, [0, 2]].astype(np.float64)
        if not s.any():
            continue
        p = position[r, [0, 2]].astype(np.float64)
        tries = [(1.0, 0.0)] + [(1.0, sign * a) for a in sidestep for sign in (-1.0, 1.0)]
        tries += [(0.5, a) for _, a in tries]
        for scale, angle in tries:
            c, sn = math.cos(angle), math.sin(angle)
            d32 = np.array([scale * (c * s[0] + sn * s[1]), scale * (-sn * s[0] + c * s[1])]).astype(np.float32)
            q = (position[r, [0, 2]] + d32).astype(np.float64)
            path = shapely.LineString([p, q]) if (q != p).any() else shapely.Point(*p)
            start = shapely.distance(shapely.Point(*p), walls)
            if shapely.distance(path, walls) ** 2 < min(float(radius[r]) ** 2, start ** 2) * (1 - 1e-9):
                continue
            blocked = False
            for o in range(len(position)):
                if o == r:
                    continue
                limit = float(radius[r]) + float(radius[o])
                other = shapely.Point(*where[o].astype(np.float64))
                apart = float(np.sum((where[o].astype(np.float64) - p) ** 2)) >= limit * limit * (1 - 1e-6)
                if apart and shapely.distance(path, other) ** 2 < limit * limit * (1 - 1e-9):
                    blocked = True
                    break
            if blocked:
                continue
            step[r, 0], step[r, 2] = d32
            where[r] = position[r, [0, 2]] + d32
            break
        else:
            step[r] = 0.0
            cancelled += 1
    return step, cancelled


def tile_bands(row_counts, pieces):
    """The bands of :func:`systems.inter_collision.kernels.tile_bands` from each row of tiles' count of listed rows
    (ntz,): cut k (k = 1 .. pieces - 1) before the first even row ti >= 2 of tiles, two or more rows into the band
    and with two or more after it, where the counts of the rows before ti + 2 exceed k / ``pieces`` of them all."""
    ntz, total = len(row_counts), int(np.sum(row_counts))
    bounds = [0]
    for ti in range(2, ntz - 1, 2):
        before = int(np.sum(row_counts[:ti + 2]))
        if len(bounds) < pieces and ti - bounds[-1] >= 2 and before * pieces > len(bounds) * total:
            bounds.append(ti)
    return np.array(bounds + [ntz], np.int64)
