"""Numba kernels of the 2.5D occlusion culler: an occlusion horizon built front to back over the kd-tree.

Geometry (plan x, z relative to the eye; heights y): a prism of height h
crossed by a plan ray at distance d hides every point beyond it on that
ray whose slope ``(y - ey) / dist`` is at most ``(h - ey) / d`` (h above
the eye: d is where the ray enters the prism; h below: where it leaves,
over the roof's far edge). The horizon keeps, per azimuth bin, claims of
such slopes that hold for every ray of the bin, each with the distance
from which on it holds (``H``, ``D``: (bins, steps), ``steps``: how many
a bin has): the union of the occluders' shadow volumes,
discretised conservatively (the role of the thesis' shadow-volume BSP). A
bin covered by two occluders that each cover only part of it (two
buildings touching) is fused through its left and right chains.

The kd-tree is walked front to back (the child on the eye's side first),
so the occluders arrive nearest first and each bin's claims grow with
distance; a bin keeps them as a few steps (slope, from distance), a
Pareto front. A node whose box (its tiles dilated by the agents' reach,
up to its geometry or the highest agent) is outside the frustum or below
the horizon is skipped whole, a leaf reached is marked with the frame and
adds its occluder. Then, in parallel, agents in unmarked leaves are
hidden and the others' cylinders are tested against the finished
horizon: a step counts for an agent only from its distance on, so an
occluder behind the agent never hides it. Blocks of 32 bins keep the
lowest last-step slope and farthest last-step distance for quick
queries.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

BLOCK = 32
TWO_PI = 2.0 * math.pi


class HorizonBins(NamedTuple):
    """The occlusion horizon (module docstring) as the kernels take it: ``H``, ``D`` (bins, steps) the claimed
    slopes and the distances they hold from, ``steps`` (bins,) int64 how many each bin keeps, ``chains``
    (bins, 6), and per block of ``BLOCK`` bins ``block_h`` / ``block_d``. Written by the serial kernels
    (:func:`add_occluder`), read by the parallel one (:func:`test_agents`): the rule of
    :class:`engine.city.walls.WallGrid`."""

    H: np.ndarray
    D: np.ndarray
    steps: np.ndarray
    chains: np.ndarray
    block_h: np.ndarray
    block_d: np.ndarray


@nb.njit(cache=True, inline="always")
def _wrap(a):
    """An angle in (-pi, pi]."""
    a = np.fmod(a + math.pi, TWO_PI)
    if a < 0.0:
        a += TWO_PI
    return a - math.pi


@nb.njit(cache=True)
def rect_span(x0, z0, x1, z1):
    """Azimuth interval (lo, hi), unwrapped (hi - lo < pi), of a rect seen from the origin outside it."""
    centre = math.atan2(0.5 * (z0 + z1), 0.5 * (x0 + x1))
    lo, hi = 0.0, 0.0
    for k in range(4):
        x = x0 if k % 2 == 0 else x1
        z = z0 if k < 2 else z1
        d = _wrap(math.atan2(z, x) - centre)
        if k == 0 or d < lo:
            lo = d
        if k == 0 or d > hi:
            hi = d
    return centre + lo, centre + hi


@nb.njit(cache=True, inline="always")
def rect_distance(x0, z0, x1, z1):
    """Plan distance from the origin to the rect (0 inside)."""
    dx = max(x0, 0.0, -x1)
    dz = max(z0, 0.0, -z1)
    return math.sqrt(dx * dx + dz * dz)


@nb.njit(cache=True, inline="always")
def _far_corner(x0, z0, x1, z1):
    dx = max(abs(x0), abs(x1))
    dz = max(abs(z0), abs(z1))
    return math.sqrt(dx * dx + dz * dz)


@nb.njit(cache=True)
def _slab(lo, hi, c):
    """Ray parameter interval (t_in, t_out) inside lo <= t * c <= hi (from the origin)."""
    if abs(c) < 1e-300:
        if lo <= 0.0 <= hi:
            return -np.inf, np.inf
        return np.inf, -np.inf
    a, b = lo / c, hi / c
    return (a, b) if a < b else (b, a)


@nb.njit(cache=True)
def entry_exit(x0, z0, x1, z1, theta):
    """Distances where the ray at ``theta`` enters and leaves the rect (enter > leave: it misses)."""
    tx0, tx1 = _slab(x0, x1, math.cos(theta))
    tz0, tz1 = _slab(z0, z1, math.sin(theta))
    return max(tx0, tz0, 0.0), min(tx1, tz1)


@nb.njit(cache=True, inline="always")
def _line_distance(p, phi, theta):
    """Distance along the ray ``theta`` to a line at distance p > 0 whose normal points at ``phi``."""
    c = math.cos(theta - phi)
    return p / c if c > 1e-12 else np.inf


@nb.njit(cache=True)
def _line_min(p, phi, a, b):
    """Minimum over [a, b] of the distance to the line (p, phi): p where the normal lies in the range."""
    d = np.fmod(phi - a, TWO_PI)
    if d < 0.0:
        d += TWO_PI
    if d <= b - a:
        return p
    return min(_line_distance(p, phi, a), _line_distance(p, phi, b))


@nb.njit(cache=True)
def exit_bounds(x0, z0, x1, z1, a, b):
    """A lower and an upper bound, over the rays of [a, b] (all hitting the rect), of where they leave it.

    The leaving distance is the distance to one of the far lines; each is
    p / cos(theta - phi), convex, so its minimum is p (normal inside the
    range) or an end, and its maximum an end.
    """
    lower, upper_x, upper_z = np.inf, -np.inf, -np.inf
    for axis in range(2):
        lo, hi = (x0, x1) if axis == 0 else (z0, z1)
        for side in range(2):
            v = hi if side == 0 else lo
            if (side == 0 and hi < 0.0) or (side == 1 and lo > 0.0):
                continue  # a near line (the rect wholly on its far side): rays enter there
            if v == 0.0:
                continue  # the eye on that line: rays along it never reach it (the other axis bounds them)
            phi = (0.0 if v > 0.0 else math.pi) + (0.0 if axis == 0 else 0.5 * math.pi)
            p = abs(v)
            lower = min(lower, _line_min(p, phi, a, b))
            top = max(_line_distance(p, phi, a), _line_distance(p, phi, b))
            if axis == 0:
                upper_x = max(upper_x, top)
            else:
                upper_z = max(upper_z, top)
    if upper_x < 0.0:
        upper_x = np.inf
    if upper_z < 0.0:
        upper_z = np.inf
    return lower, min(upper_x, upper_z)


@nb.njit(cache=True)
def occluder_value(x0, z0, x1, z1, h, ey, a, b):
    """(slope, from distance) the prism over the rect guarantees for every ray in [a, b]; slope -inf: none."""
    if h >= ey:
        e0, l0 = entry_exit(x0, z0, x1, z1, a)
        e1, l1 = entry_exit(x0, z0, x1, z1, b)
        if e0 > l0 + 1e-9 or e1 > l1 + 1e-9:
            return -np.inf, np.inf  # an end ray misses (rounding at a corner): claim nothing
        d = max(e0, e1)
        if not (d > 0.0):
            return -np.inf, np.inf
        return (h - ey) / d, d
    lower, upper = exit_bounds(x0, z0, x1, z1, a, b)
    if not (lower > 0.0) or not (upper < np.inf):
        return -np.inf, np.inf
    return (h - ey) / lower, upper


@nb.njit(cache=True)
def reset_horizon(H, D, steps, chains, block_h, block_d, width):
    """An empty horizon: no bin covered; chains hold no piece (left reach 0, right start ``width``)."""
    steps[:] = 0
    block_h[:] = -np.inf
    block_d[:] = np.inf
    for b in range(H.shape[0]):
        chains[b, 0], chains[b, 1], chains[b, 2] = 0.0, np.inf, 0.0      # left: reach, slope, from
        chains[b, 3], chains[b, 4], chains[b, 5] = width, np.inf, 0.0  # right: start, slope, from


@nb.njit(cache=True)
def _cover(H, D, steps, b, s, d):
    """Bin b is hidden up to slope s from distance d on: kept in the bin's steps, a Pareto front sorted by
    distance with rising slopes (an entry another one beats on both is dropped; when the front is full, its
    second entry goes: the claim only shrinks)."""
    n = steps[b]
    for k in range(n):
        if D[b, k] <= d and H[b, k] >= s:
            return
    m = 0
    for k in range(n):
        if not (D[b, k] >= d and H[b, k] <= s):
            H[b, m], D[b, m] = H[b, k], D[b, k]
            m += 1
    if m == H.shape[1]:
        if m == 1:
            m = 0
        else:
            for k in range(1, m - 1):
                H[b, k], D[b, k] = H[b, k + 1], D[b, k + 1]
            m -= 1
    pos = m
    while pos > 0 and D[b, pos - 1] > d:
        H[b, pos], D[b, pos] = H[b, pos - 1], D[b, pos - 1]
        pos -= 1
    H[b, pos], D[b, pos] = s, d
    steps[b] = m + 1


@nb.njit(cache=True, inline="always")
def _bin_hides(H, D, steps, b, slope, near):
    """Whether bin b hides slope ``slope`` at distance ``near``: its highest step valid there (slopes rise
    with distance, so the last one whose distance is within ``near``)."""
    for k in range(steps[b] - 1, -1, -1):
        if D[b, k] <= near:
            return H[b, k] > slope
    return False


@nb.njit(cache=True)
def _piece(H, D, steps, chains, b, u, v, s, d, width):
    """Occluder piece covering offsets [u, v] of bin b with (s, d) (u = 0, v = width: anchored at that edge),
    fused with the bin's chains: a piece anchored at an edge replaces a shorter chain there (coverage first);
    one that only touches a chain extends it with the lower slope and the farther distance."""
    if u <= 0.0 and v >= width:
        _cover(H, D, steps, b, s, d)
        return
    if u <= chains[b, 0] and v > chains[b, 0]:
        if u <= 0.0:
            chains[b, 0], chains[b, 1], chains[b, 2] = v, s, d
        else:
            chains[b, 0] = v
            chains[b, 1] = min(chains[b, 1], s)
            chains[b, 2] = max(chains[b, 2], d)
    if v >= chains[b, 3] and u < chains[b, 3]:
        if v >= width:
            chains[b, 3], chains[b, 4], chains[b, 5] = u, s, d
        else:
            chains[b, 3] = u
            chains[b, 4] = min(chains[b, 4], s)
            chains[b, 5] = max(chains[b, 5], d)
    if chains[b, 0] >= chains[b, 3]:  # the two chains meet: the bin is covered
        _cover(H, D, steps, b, min(chains[b, 1], chains[b, 4]), max(chains[b, 2], chains[b, 5]))


@nb.njit(cache=True)
def _refresh_blocks(H, D, steps, block_h, block_d, k0, k1):
    """Per block of bins touched, the lowest last-step slope and the farthest last-step distance."""
    bins = H.shape[0]
    for blk in range((k0 % bins) // BLOCK, (k0 % bins) // BLOCK + (k1 - k0) // BLOCK + 2):
        blk %= block_h.shape[0]
        mh, md = np.inf, -np.inf
        for b in range(blk * BLOCK, blk * BLOCK + BLOCK):
            last = steps[b] - 1
            mh = min(mh, H[b, last] if last >= 0 else -np.inf)
            md = max(md, D[b, last] if last >= 0 else np.inf)
        block_h[blk], block_d[blk] = mh, md


@nb.njit(cache=True)
def add_occluder(H, D, steps, chains, block_h, block_d, x0, z0, x1, z1, h, ey):
    """Add the prism of height ``h`` over the eye-relative rect (the eye outside it) to the horizon."""
    bins = H.shape[0]
    width = TWO_PI / bins
    lo_a, hi_a = rect_span(x0, z0, x1, z1)
    k0 = int(math.floor((lo_a + math.pi) / width))
    k1 = int(math.floor((hi_a + math.pi) / width))
    for k in range(k0, k1 + 1):
        lo = -math.pi + k * width
        a, b = max(lo, lo_a), min(lo + width, hi_a)
        if b <= a:
            continue
        s, d = occluder_value(x0, z0, x1, z1, h, ey, a, b)
        if s == -np.inf:
            continue
        u = 0.0 if lo_a <= lo else a - lo  # exact edge flags: lo + width - lo need not equal width
        v = width if hi_a >= lo + width else b - lo
        _piece(H, D, steps, chains, k % bins, u, v, s, d, width)
    _refresh_blocks(H, D, steps, block_h, block_d, k0, k1)


@nb.njit(cache=True)
def span_hidden(H, D, steps, block_h, block_d, lo_a, hi_a, slope, near):
    """Whether every bin over azimuths [lo_a, hi_a] hides slope ``slope`` for points ``near`` m away or more
    (a whole block at once where its last steps all do, else bin by bin)."""
    bins = H.shape[0]
    width = TWO_PI / bins
    k0 = int(math.floor((lo_a + math.pi) / width))
    k1 = int(math.floor((hi_a + math.pi) / width))
    if k1 - k0 >= bins:
        return False
    k = k0
    while k <= k1:
        b = k % bins
        if b % BLOCK == 0 and k + BLOCK - 1 <= k1:
            blk = b // BLOCK
            if not (block_h[blk] > slope and block_d[blk] <= near):
                for q in range(b, b + BLOCK):
                    if not _bin_hides(H, D, steps, q, slope, near):
                        return False
            k += BLOCK
            continue
        if not _bin_hides(H, D, steps, b, slope, near):
            return False
        k += 1
    return True


@nb.njit(cache=True)
def box_hidden(H, D, steps, block_h, block_d, x0, z0, x1, z1, top, ey):
    """Whether the eye-relative box (rect, up to ``top``) is hidden by the horizon."""
    near = rect_distance(x0, z0, x1, z1)
    if near <= 0.0:
        return False
    lo_a, hi_a = rect_span(x0, z0, x1, z1)
    slope = (top - ey) / near if top > ey else (top - ey) / _far_corner(x0, z0, x1, z1)
    return span_hidden(H, D, steps, block_h, block_d, lo_a, hi_a, slope, near)


@nb.njit(cache=True)
def disc_hidden(H, D, steps, block_h, block_d, x, z, radius, top, ey):
    """Whether the eye-relative upright cylinder (disc centre x, z, ``radius``, up to ``top``) is hidden."""
    dist = math.sqrt(x * x + z * z)
    if not (dist > radius * 1.000001):
        return False
    half = math.asin(radius / dist)
    centre = math.atan2(z, x)
    near = dist - radius
    slope = (top - ey) / near if top > ey else (top - ey) / (dist + radius)
    return span_hidden(H, D, steps, block_h, block_d, centre - half, centre + half, slope, near)


@nb.njit(cache=True)
def box_outside(planes, x0, y0, z0, x1, y1, z1):
    """Whether the eye-relative box lies wholly outside one of the frustum planes (6, 4) (normals inward)."""
    for p in range(planes.shape[0]):
        a, b, c = planes[p, 0], planes[p, 1], planes[p, 2]
        x = x1 if a > 0.0 else x0  # the corner farthest along the plane's normal
        y = y1 if b > 0.0 else y0
        z = z1 if c > 0.0 else z0
        if a * x + b * y + c * z + planes[p, 3] < 0.0:
            return True
    return False


@nb.njit(cache=True, parallel=True)
def assign_leaves(position, centre_y, radius, eye, planes, tiles, x0, z0, tile, leaf_of, hidden, present):
    """Per agent its leaf (-1: off the tiles, or its sphere outside the frustum's side and near planes) and
    ``hidden`` 1 for those with a leaf (cleared when a test finds them visible); ``present`` (nodes,) uint8,
    zeroed before, gets 1 for every leaf holding one (threads may write the same 1 at once: harmless)."""
    nz, nx = tiles.shape
    inv = 1.0 / tile
    p0, p1, p2, p3, p4 = planes[0], planes[1], planes[2], planes[3], planes[4]
    for r in nb.prange(position.shape[0]):
        px, pz = np.float64(position[r, 0]), np.float64(position[r, 2])
        x, y, z = px - eye[0], np.float64(position[r, 1]) + centre_y - eye[1], pz - eye[2]
        # the side and near planes first (the far one is thousands of metres out): most agents fail here,
        # before the tile table is read
        d = min(p0[0] * x + p0[1] * y + p0[2] * z + p0[3], p1[0] * x + p1[1] * y + p1[2] * z + p1[3],
                p2[0] * x + p2[1] * y + p2[2] * z + p2[3], p3[0] * x + p3[1] * y + p3[2] * z + p3[3],
                p4[0] * x + p4[1] * y + p4[2] * z + p4[3])
        leaf = -1
        if d >= -radius:
            fx, fz = (px - x0) * inv, (pz - z0) * inv
            if fx >= 0.0 and fz >= 0.0 and fx < nx and fz < nz:  # NaN fails every comparison
                leaf = tiles[int(fz), int(fx)]
                present[leaf] = 1
        leaf_of[r] = leaf
        hidden[r] = 1 if leaf >= 0 else 0


@nb.njit(cache=True, parallel=True)
def test_agents(position, top_offset, radius, eye, leaf_of, leaf_mark, frame, horizon, hidden):
    """Per agent: off the tiles or outside the frustum, not flagged; in a leaf not reached this frame, hidden;
    else its cylinder against the finished horizon (the :class:`HorizonBins` ``horizon``; its steps say from
    which distance each slope holds, so an occluder behind the agent never counts)."""
    H, D, steps, block_h, block_d = horizon.H, horizon.D, horizon.steps, horizon.block_h, horizon.block_d
    for r in nb.prange(position.shape[0]):
        leaf = leaf_of[r]
        if leaf < 0:
            hidden[r] = 0
        elif leaf_mark[leaf] != frame:
            hidden[r] = 1
        else:
            hidden[r] = 1 if disc_hidden(H, D, steps, block_h, block_d, np.float64(position[r, 0]) - eye[0],
                                         np.float64(position[r, 2]) - eye[2], radius,
                                         np.float64(position[r, 1]) + top_offset, eye[1]) else 0


@nb.njit(cache=True)
def propagate(child, present):
    """A node holds agents if a child does (parents are stored before children)."""
    for k in range(child.shape[0] - 1, -1, -1):
        if child[k, 0] >= 0:
            present[k] = present[child[k, 0]] | present[child[k, 1]]


@nb.njit(cache=True)
def walk_tree(top, radius, eye, planes, near_reach, excluded, tree, present, horizon, leaf_mark, frame):
    """The front-to-back walk of the :class:`engine.city.occluders.TreeArrays` ``tree``: mark the leaves reached
    with ``frame`` and add their occluders to the :class:`HorizonBins` ``horizon``; a node with neither agents
    (``present``) nor occluders beneath, or whose box (dilated by ``radius``, up to its geometry or, holding
    agents, ``top``, the highest agent) is outside the frustum or below the horizon, is skipped whole. Returns
    (leaves reached, occluders added)."""
    box, child, height, owner, node_top = tree.box, tree.child, tree.height, tree.owner, tree.top
    x0, z0, tile = tree.x0, tree.z0, tree.tile
    H, D, steps, chains = horizon.H, horizon.D, horizon.steps, horizon.chains
    block_h, block_d = horizon.block_h, horizon.block_d
    nodes = box.shape[0]
    ex, ey, ez = eye[0], eye[1], eye[2]
    stack = np.empty(2 * nodes + 2, np.int64)
    stack[0] = 0
    sp = 1
    visited, added = 0, 0
    while sp > 0:
        sp -= 1
        node = stack[sp]
        if present[node] == 0 and node_top[node] <= 0.0:
            continue  # nothing to find and nothing that occludes
        node_high = max(top if present[node] else -np.inf, np.float64(node_top[node]))
        bx0 = x0 + box[node, 2] * tile - ex - radius
        bz0 = z0 + box[node, 0] * tile - ez - radius
        bx1 = x0 + box[node, 3] * tile - ex + radius
        bz1 = z0 + box[node, 1] * tile - ez + radius
        if box_outside(planes, bx0, -ey - 2.0 * radius, bz0, bx1, node_high - ey, bz1):  # spheres reach below 0
            continue
        if box_hidden(H, D, steps, block_h, block_d, bx0, bz0, bx1, bz1, node_high, ey):
            continue
        a, b = child[node, 0], child[node, 1]
        if a >= 0:
            # front to back: the child holding the eye's side of the split first
            if box[a, 3] != box[node, 3]:
                near_first = ex < x0 + box[a, 3] * tile
            else:
                near_first = ez < z0 + box[a, 1] * tile
            if near_first:
                stack[sp], stack[sp + 1] = b, a
            else:
                stack[sp], stack[sp + 1] = a, b
            sp += 2
            continue
        visited += 1
        leaf_mark[node] = frame
        if height[node] > 0.0 and not ((owner[node, 0] >= 0 and excluded[owner[node, 0]])
                                       or (owner[node, 1] >= 0 and excluded[owner[node, 1]])):
            rx0, rz0 = x0 + box[node, 2] * tile - ex, z0 + box[node, 0] * tile - ez
            rx1, rz1 = x0 + box[node, 3] * tile - ex, z0 + box[node, 1] * tile - ez
            if rect_distance(rx0, rz0, rx1, rz1) > near_reach:
                add_occluder(H, D, steps, chains, block_h, block_d, rx0, rz0, rx1, rz1, np.float64(height[node]),
                             ey)
                added += 1
    return visited, added


def occlusion_cull(position, top_offset, radius, eye, planes, near_reach, excluded, tree, horizon, hidden, leaf_mark,
                   frame, leaf_of, present):
    """Mark ``hidden`` (n,) uint8 the agents no ray from ``eye`` can reach past the tree's occluders.

    position : (n, 3) float32 feet; an agent is the upright cylinder of
    ``radius`` around its feet up to ``top_offset`` above them. eye (3,)
    float64; ``planes`` (6, 4) the view's frustum, eye-relative: nodes
    wholly outside it are skipped (their agents are outside it too, and an
    occluder there crosses no sight line inside it past the near plane).
    Occluders nearer than ``near_reach`` in plan (the near plane could cut
    them open) and those of footprints flagged in ``excluded`` (the eye is
    inside them) are left out. Agents off the tiles, or whose sphere
    (``top_offset - radius`` over the feet) is outside the frustum, are not
    flagged (the selection culls the latter). ``horizon`` is (H, D, steps,
    chains, block_h, block_d), a :class:`HorizonBins`; ``leaf_mark`` gets ``frame`` for every leaf
    reached; scratch ``leaf_of`` (n,) int32, ``present`` (nodes,) uint8.
    Returns (leaves reached, occluders added).
    """
    H, D, steps, chains, block_h, block_d = horizon.H, horizon.D, horizon.steps, horizon.chains, horizon.block_h, \
        horizon.block_d
    t = tree
    reset_horizon(H, D, steps, chains, block_h, block_d, TWO_PI / H.shape[0])
    present[:] = 0
    assign_leaves(position, top_offset - radius, radius, eye, planes, t.tiles, t.x0, t.z0, t.tile, leaf_of, hidden,
                  present)
    propagate(t.child, present)
    top = float(position[:, 1].max()) + top_offset if len(position) else -np.inf
    result = walk_tree(top, radius, eye, planes, near_reach, excluded, t.arrays, present, horizon, leaf_mark, frame)
    test_agents(position, top_offset, radius, eye, leaf_of, leaf_mark, frame, horizon, hidden)
    return result
