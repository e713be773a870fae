"""The steering's free distances along a direction against the plain reference: among the neighbours
(``_free_along``, its neighbours in vector lanes, and ``_free_along_many`` for several directions in one pass, the
directions in lanes) and to the walls (``wall_contact``, the directions in lanes), each written with selects."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from engine.city.walls import Walls
from systems.inter_collision import kernels
from systems.inter_collision.reference import contact_distance, wall_contact

HORIZON = 3.0
ANGLES = np.radians([0, 20, -20, 40, -40, 60, -60, 90, -90, 180])


def scratch_of(d, w, limit):
    """The neighbours' rows as the gather stores them (d, |d|^2 - l^2, d.w, |w|^2, w), and room for the rest."""
    s = np.zeros((kernels.N_S + 1, len(d)))
    s[kernels.N_X], s[kernels.N_Z] = d[:, 0], d[:, 1]
    s[kernels.N_C] = (d * d).sum(axis=1) - limit * limit
    s[kernels.N_DW] = (d * w).sum(axis=1)
    s[kernels.N_W2] = (w * w).sum(axis=1)
    s[kernels.N_WX], s[kernels.N_WZ] = w[:, 0], w[:, 1]
    return s


def directions(e):
    """The unit directions the kernel compares: e turned towards its right by each of ``ANGLES``."""
    c, s = np.cos(ANGLES), np.sin(ANGLES)
    return np.stack([e[0] * c - e[1] * s, e[1] * c + e[0] * s], axis=1)


def reference(d, w, limit, u, v0):
    """(free among them moving at v0, free among them standing at unit speed) along u."""
    moving = min([HORIZON] + [contact_distance(d[k], u, w[k], limit[k], v0, HORIZON) for k in range(len(d))])
    standing = min([HORIZON] + [contact_distance(d[k], u, np.zeros(2), limit[k], 1.0, HORIZON)
                                for k in range(len(d))])
    return moving, standing


def both(d, w, limit, e, v0):
    """The kernels' free distances along every direction: one at a time and all in one pass."""
    scratch = scratch_of(d, w, limit)
    one = np.array([kernels._free_along(scratch, len(d), *u, v0, HORIZON) for u in directions(e)])
    dirs = np.zeros((8, len(ANGLES)))
    kernels._free_along_many(scratch, len(d), e[0], e[1], np.cos(ANGLES), np.sin(ANGLES), 0, v0, HORIZON, dirs)
    return one, dirs[[2, 6]].T


@pytest.mark.parametrize("seed", range(4))
def test_free_distances_match_the_reference(seed):
    """Seeded neighbours all round (some overlapping me, approaching or not), moving any way: each direction's
    free distances as the reference gives them, and the one-pass kernel the same bit for bit as one at a time."""
    rng = np.random.default_rng(seed)
    n = 14
    d = rng.uniform(-3.0, 3.0, (n, 2))
    d[:3] *= 0.1  # closer than the sum of radii
    w = rng.normal(0.0, 1.0, (n, 2))
    w[rng.random(n) < 0.3] = 0.0
    limit = rng.uniform(0.4, 0.6, n)
    angle = rng.uniform(0, 2 * math.pi)
    e = np.array([math.sin(angle), math.cos(angle)])
    v0 = rng.uniform(0.5, 2.0)
    one, many = both(d, w, limit, e, v0)
    np.testing.assert_array_equal(many, one)
    want = np.array([reference(d, w, limit, u, v0) for u in directions(e)])
    np.testing.assert_allclose(one, want, rtol=1e-9, atol=1e-12)
    far = slice(3, None)  # only the far ones, so the overlapping do not zero every direction
    one, many = both(d[far], w[far], limit[far], e, v0)
    np.testing.assert_array_equal(many, one)
    want = np.array([reference(d[far], w[far], limit[far], u, v0) for u in directions(e)])
    np.testing.assert_allclose(one, want, rtol=1e-9, atol=1e-12)
    assert (want[:, 0] < HORIZON).any() and (want[:, 0] > 0.0).any(), "some directions meet someone, not at once"


def test_a_neighbour_walking_with_me_is_never_met():
    """One ahead walking exactly my velocity (relative speed 0: the quadratic's leading term is 0 for the
    direction ahead and for the one straight back at half pace): free for the horizon among them moving, no
    division by zero; as they stand, it is 0.5 m ahead. One overlapping me and walking away: free; approaching: 0."""
    e, v0 = np.array([1.0, 0.0]), 1.5  # exact in binary, so w - v0 e is exactly 0
    d, w, limit = np.array([[1.0, 0.0]]), np.array([[1.5, 0.0]]), np.array([0.5])
    one, many = both(d, w, limit, e, v0)
    np.testing.assert_array_equal(many, one)
    assert one[0, 0] == HORIZON and one[0, 1] == pytest.approx(0.5)
    behind = both(-d, -w * 0.5, limit, e, v0 * 0.5)[0]  # turned 180 degrees: the one behind walking away
    assert behind[-1, 0] == HORIZON and math.isfinite(behind[-1, 1])
    d = np.array([[0.2, 0.0]])
    away = both(d, np.array([[3.0, 0.0]]), limit, e, v0)[0]
    toward = both(d, np.array([[-3.0, 0.0]]), limit, e, v0)[0]
    assert away[0, 0] == HORIZON and toward[0, 0] == 0.0
    assert away[0, 1] == 0.0 and toward[0, 1] == 0.0  # as they stand, a body overlapping ahead blocks the way


def wall_scene(seed):
    """Random walls in a 20 m box and its edges (axis-aligned), bucketed with the default 1.5 m reach."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(2.0, 18.0, (12, 2))
    inner = np.concatenate([a, a + rng.normal(0.0, 3.0, (12, 2))], axis=1)
    edges = np.array([(0, 0, 20, 0), (20, 0, 20, 20), (20, 20, 0, 20), (0, 20, 0, 0)], float)
    walls = Walls(np.concatenate([inner, edges]), 0.0, 0.0, 20.0, 20.0, 1.0)
    return walls, shapely.multilinestrings([[(p, q), (u, v)] for p, q, u, v in walls.segments])


def contact(walls, p, e, radius, horizon):
    """The kernel's free distance to the walls along each of ``directions(e)`` from p."""
    grid = walls.grid
    u = directions(e)
    dirs = np.zeros((8, len(u)))
    dirs[0], dirs[1] = u[:, 0], u[:, 1]
    kernels.wall_contact(grid.starts, grid.items, grid.segments, grid.x0, grid.z0, grid.inv, grid.nz, grid.nx,
                         p[0], p[1], dirs, 0, len(u), radius, horizon)
    return dirs[4]


@pytest.mark.parametrize("seed", range(3))
def test_wall_contact_matches_the_reference(seed):
    """From seeded points clear of the walls, along directions all round (some straight along the box's edges,
    which they never come nearer): the first touch, as shapely's bisection finds it; from points touching a wall,
    0 along every direction into it, as the reference says."""
    walls, lines = wall_scene(seed)
    rng = np.random.default_rng(seed)
    radius, horizon = 0.25, walls.reach - 0.25
    points = [np.array([5.3, 0.6]), np.array([0.6, 7.7])]  # beside the bottom and left edges, walking along them
    heading = [np.array([1.0, 0.0]), np.array([0.0, 1.0])]
    while len(points) < 40:
        p = rng.uniform(0.3, 19.7, 2)
        if shapely.distance(shapely.Point(*p), lines) >= radius + 0.01:
            angle = rng.uniform(0, 2 * math.pi)
            points.append(p)
            heading.append(np.array([math.sin(angle), math.cos(angle)]))
    met = 0
    for p, e in zip(points, heading):
        got = contact(walls, p, e, radius, horizon)
        want = [wall_contact(lines, p, u, radius, horizon) for u in directions(e)]
        np.testing.assert_allclose(got, want, atol=1e-6)
        met += (got < horizon).sum()
    assert met > 20, "some directions meet a wall within the horizon"
    assert (contact(walls, points[0], heading[0], radius, horizon)[[0, -1]] == horizon).all(), \
        "along the edge and back: never nearer to it"
    touching = np.array([5.3, 0.2])  # 0.2 m from the bottom edge, radius 0.25
    got = contact(walls, touching, np.array([1.0, 0.0]), radius, horizon)
    into = directions(np.array([1.0, 0.0]))[:, 1] < 0.0
    assert into.any() and (got[into] == 0.0).all()
    want = [wall_contact(lines, touching, u, radius, horizon) for u in directions(np.array([1.0, 0.0]))[into]]
    np.testing.assert_array_equal(want, 0.0)
