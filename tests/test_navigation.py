"""Navigation: kernels against references, the thesis' rules, hard cases, a long run."""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import pytest
import shapely

from engine import InvalidValueError, World
from engine.city.heightmap import Heightmap, walkable_mask
from engine.city.model import City, load_city
from engine.city.procedural import make_city
from engine.testing import step_guarded
from systems.goals import FlowField
from systems.goals import kernels as goal_kernels
from systems.goals import reference as goal_reference
from engine.city.walls import Walls, lists_walls, point_segment_d2, segments_d2, step_clear, surely_clear
from systems.heightmap_avoidance import kernels as avoid_kernels
from systems.heightmap_avoidance import reference as avoid_reference
from systems.inter_collision import CollisionGrid, InterCollision
from systems.inter_collision.system import INDEX
from systems.inter_collision import kernels as grid_kernels
from systems.inter_collision import reference as inter_reference
from systems.locomotion import Locomotion
from systems.locomotion import kernels as walk_kernels
from systems.locomotion import reference as walk_reference
from systems.navigation import NavigationPlugin, Walkable
from systems.navigation_metrics import CrowdMetrics, neighbour_pairs, neighbour_pairs_reference
from systems.navigation_settings import NavigationSettings
from systems.spatial_sort import SpatialSort

RNG = np.random.default_rng(2024)


def random_heightmap(nz=30, nx=40, cell=0.5, seed=0):
    rng = np.random.default_rng(seed)
    heights = np.zeros((nz, nx), np.float32)
    for _ in range(12):
        i, j = rng.integers(0, nz - 4), rng.integers(0, nx - 4)
        heights[i:i + rng.integers(1, 5), j:j + rng.integers(1, 5)] = rng.choice([0.2, 0.4, 3.0, 8.0])
    return Heightmap(heights, -nx * cell / 2, -nz * cell / 2, cell)


def agents_on(hm, n, seed=0, spread=0.45):
    rng = np.random.default_rng(seed)
    nz, nx = hm.shape
    position = np.zeros((n, 3), np.float32)
    position[:, 0] = hm.x0 + rng.uniform(0, nx * hm.cell, n)
    position[:, 2] = hm.z0 + rng.uniform(0, nz * hm.cell, n)
    position[:, 1] = hm.sample(position[:, 0], position[:, 2])
    return position, rng.uniform(0, 2 * np.pi, n).astype(np.float32), rng.uniform(0.8, 1.8, n).astype(np.float32)


# -- kernels against references ---------------------------------------------------------------
def test_distance_field_buckets_give_the_heaps_distances_bit_for_bit():
    """Dial's buckets settle cells in another order than a heap: the distances must not change by a bit, with costs
    from 1 to 200 (many buckets, reused round and round), thin walls, a long corridor, one lone cell and costs
    MAX_COST_RATIO apart (the most buckets)."""
    cases = []
    for seed in range(6):
        rng = np.random.default_rng(seed)
        walkable = rng.random((21, 26)) > 0.3
        walkable[3, 4] = True
        cost = rng.uniform(1.0, 1.0 + 200.0 * rng.random(), walkable.shape).astype(np.float32)
        blocked = random_walls(seed, k=6, size=12.5).moves(0.0, 0.0, 0.5, walkable.shape) if seed % 2 else \
            np.zeros(walkable.shape, np.uint8)
        cases.append((walkable, cost, blocked, 3, 4, 0.5))
    corridor = np.ones((1, 3000), bool)
    cases.append((corridor, np.ones(corridor.shape, np.float32), np.zeros(corridor.shape, np.uint8), 0, 1500, 0.25))
    rng = np.random.default_rng(9)  # costs as far apart as the buckets take: 56,572 of them
    wide = np.where(rng.random((17, 19)) < 0.2, goal_kernels.MAX_COST_RATIO, rng.uniform(1.0, 2.0, (17, 19)))
    wide[8, 9] = 1.0
    cases.append((np.ones(wide.shape, bool), wide.astype(np.float32), np.zeros(wide.shape, np.uint8), 8, 9, 0.5))
    for walkable, cost, blocked, gi, gj, cell in cases:
        out = np.empty(walkable.shape, np.float32)
        assert goal_kernels.distance_field(walkable, cost, blocked, gi, gj, cell, out) == 1
        np.testing.assert_array_equal(out, goal_reference.distance_field_heap(walkable, cost, blocked, gi, gj, cell))
    lone = np.empty((1, 1), np.float32)
    goal_kernels.distance_field(np.ones((1, 1), bool), np.full((1, 1), 7.0, np.float32), np.zeros((1, 1), np.uint8),
                                0, 0, 1.0, lone)
    assert lone[0, 0] == 0.0
    along = np.empty(corridor.shape, np.float32)  # 3,000 cells of 0.25 m from one end: exact multiples of 0.25
    goal_kernels.distance_field(corridor, np.ones(corridor.shape, np.float32), np.zeros(corridor.shape, np.uint8),
                                0, 0, 0.25, along)
    np.testing.assert_array_equal(along[0], 0.25 * np.arange(3000))


def test_flow_fields_are_each_goals_heap_distances_and_descent_headings():
    """The parallel kernel shares one table of open moves between goals: each goal's distances are still the
    heap's bit for bit and its headings the plain descent's (moves onto unwalkable cells, thin walls, corners,
    the grid's edges), for two goals at once and a goal on an unwalkable cell."""
    for seed in range(4):
        rng = np.random.default_rng(40 + seed)
        walkable = rng.random((19, 24)) > 0.3
        cells = np.array([[2, 3], [15, 20], [9, 11]], np.int64)
        walkable[cells[0, 0], cells[0, 1]] = walkable[cells[1, 0], cells[1, 1]] = True
        walkable[cells[2, 0], cells[2, 1]] = False
        cost = rng.uniform(1.0, 30.0, walkable.shape).astype(np.float32)
        blocked = random_walls(seed, k=8, size=12.0).moves(0.0, 0.0, 0.5, walkable.shape)
        assert blocked.any()
        distance = np.empty((3,) + walkable.shape, np.float32)
        way = np.empty(distance.shape, np.uint8)
        bad = goal_kernels.flow_fields(walkable, cost, blocked, cells, np.arange(3), 0.5, distance, way)
        heading = goal_kernels.WAY_HEADINGS[way]
        assert bad == 1
        for g in range(2):
            want = goal_reference.distance_field_heap(walkable, cost, blocked, *cells[g], 0.5)
            np.testing.assert_array_equal(distance[g], want)
            np.testing.assert_array_equal(heading[g], goal_reference.descent_headings(want, walkable, blocked))
            assert np.isnan(heading[g][cells[g, 0], cells[g, 1]]) and np.isnan(heading[g][~walkable]).sum() < (
                ~walkable).sum()  # an unwalkable cell next to the walkable ones still points out of itself
        assert np.isinf(distance[2]).all() and np.isnan(heading[2]).all()
        alone = np.empty(walkable.shape, np.uint8)
        goal_kernels.descent_ways(distance[0], walkable, blocked, alone)
        np.testing.assert_array_equal(alone, way[0])
        assert (way[2] == goal_kernels.NO_MOVE).all()


def test_distance_field_refuses_a_cost_that_is_not_positive_and_finite():
    walkable = np.ones((4, 5), bool)
    for bad in (0.0, -1.0, np.inf, np.nan):
        cost = np.ones(walkable.shape, np.float32)
        cost[2, 3] = bad
        with pytest.raises(ValueError, match="positive and finite"):
            goal_kernels.distance_field(walkable, cost, np.zeros(walkable.shape, np.uint8), 0, 0, 0.5,
                                        np.empty(walkable.shape, np.float32))
    cost[2, 3] = -1.0
    walkable[2, 3] = False  # a blocked cell's cost is never read
    out = np.empty(walkable.shape, np.float32)
    assert goal_kernels.distance_field(walkable, cost, np.zeros(walkable.shape, np.uint8), 0, 0, 0.5, out) == 1
    assert np.isinf(out[2, 3]) and np.isfinite(out[walkable]).all()


def test_a_flow_field_refuses_a_negative_wall_cost():
    from systems.goals.system import build_flow_field

    hm = Heightmap(np.zeros((6, 8), np.float32), 0.0, 0.0, 0.5)
    walls = random_walls(0, k=2, size=3.0)
    for cost, keep in ((-0.5, 1.0), (math.nan, 1.0), (1.0, 0.0), (1.0, math.inf)):
        with pytest.raises(InvalidValueError, match="wall cost"):
            build_flow_field(hm, np.ones((6, 8), bool), [(1.0, 1.0)], walls=walls, keep=keep, wall_cost=cost)


def test_costs_too_far_apart_for_the_buckets_are_refused_by_name():
    """The kernel's buckets span the dearest move: a cost ratio over MAX_COST_RATIO is refused by the kernel, by
    FlowField.recompute (the engine's error) and, for a wall cost and congestion weight that could reach it, by the
    navigation plugin at set-up; a congestion weight of 100 with the default wall cost builds."""
    walkable = np.ones((3, 4), bool)
    cost = np.ones(walkable.shape, np.float32)
    cost[1, 2] = 1.0 + goal_kernels.MAX_COST_RATIO
    with pytest.raises(ValueError, match="MAX_COST_RATIO"):
        goal_kernels.distance_field(walkable, cost, np.zeros(walkable.shape, np.uint8), 0, 0, 0.5,
                                    np.empty(walkable.shape, np.float32))
    hm = Heightmap(np.zeros((10, 12), np.float32), 0.0, 0.0, 0.5)

    def plugin(**options):
        return NavigationPlugin(city=City([], [], [0.0, 0.0, 6.0, 5.0]), heightmap=hm,
                                goal_points=np.array([[1.0, 1.0]]), **options)

    world = World(seed=0)
    world.add_plugin(plugin(settings=NavigationSettings(congestion=100.0)))
    field = world.resource(FlowField)
    factor = np.ones(field.walkable.shape, np.float32)
    factor[2, 3] = 2.0 * goal_kernels.MAX_COST_RATIO
    with pytest.raises(InvalidValueError, match="costs span"):
        field.recompute([0], factor)
    refused = World(seed=0)
    with pytest.raises(InvalidValueError, match="wall_cost 20"):
        refused.add_plugin(plugin(wall_cost=20.0, settings=NavigationSettings(congestion=100.0)))
    assert not refused.has(City) and not refused.has(FlowField), "refused before anything was inserted"


def test_distance_field_matches_relaxation_reference():
    for seed in range(4):
        rng = np.random.default_rng(seed)
        walkable = rng.random((18, 23)) > 0.25
        walkable[5, 7] = True
        cost = np.ones(walkable.shape, np.float32) if seed < 2 else rng.uniform(1, 3, walkable.shape).astype(np.float32)
        walls = random_walls(seed, k=6, size=11.5)  # thin walls across the 0.5 m grid, as its move masks
        blocked = walls.moves(0.0, 0.0, 0.5, walkable.shape) if seed % 2 else np.zeros(walkable.shape, np.uint8)
        out = np.empty(walkable.shape, np.float32)
        goal_kernels.distance_field(walkable, cost, blocked, 5, 7, 0.5, out)
        np.testing.assert_allclose(out, goal_reference.distance_field(walkable, cost, blocked, 5, 7, 0.5), rtol=1e-6)
        assert out[5, 7] == 0 and np.isinf(out[~walkable]).all()
        if seed % 2:
            assert blocked.any()
            k = 4  # a move and its way back are refused alike
            i, j = np.argwhere((blocked[:, :-1] >> k) & 1)[0]
            assert (blocked[i, j + 1] >> 3) & 1


@pytest.mark.parametrize("ways", ["given", "moves"])
def test_goal_steer_matches_reference(ways):
    """Against the plain rule: on a field given outright (any float32 headings, NaN in some cells: ways of
    uint16) and on one of move codes (uint8 into WAY_HEADINGS, with codes past its end, which read as NaN and
    never out of bounds)."""
    hm = random_heightmap()
    position, heading, _ = agents_on(hm, 500, seed=1)
    goals = RNG.uniform(-8, 8, size=(4, 2))
    if ways == "given":
        field = RNG.uniform(0, 2 * np.pi, size=(4, *hm.shape)).astype(np.float32)
        field[:, ::3, ::5] = np.nan
        given = FlowField.given(goals, np.zeros_like(field), field, hm.x0, hm.z0, hm.cell)
        assert given.way.dtype == np.uint16
        np.testing.assert_array_equal(given.heading, field)  # the same float32s back
        way, values = given.way, given.headings
    else:
        way = RNG.integers(0, len(goal_kernels.WAY_HEADINGS) + 3, size=(4, *hm.shape)).astype(np.uint8)
        values = goal_kernels.WAY_HEADINGS
    goal = RNG.integers(0, 4, 500).astype(np.int32)
    ids = RNG.permutation(10_000)[:500].astype(np.int64)
    velocity = RNG.normal(0, 0.5, (500, 2)).astype(np.float32)
    speed = RNG.uniform(0.8, 1.6, 500).astype(np.float32)
    waited = RNG.choice([0.0, 0.5, 1.45], 500).astype(np.float32)
    arrived = np.zeros(500, np.uint8)
    got, got_waited = heading.copy(), waited.copy()
    headings = goal_kernels.HeadingField(way, values, hm.x0, hm.z0, 1 / hm.cell)
    rules = goal_kernels.GoalRules(arrival=3.0, spread=6.0, max_turn=0.3, dt=0.1, patience=1.5, slow=0.4)
    goal_kernels.steer(position, got, goal, ids, goals, headings, rules, arrived, velocity, speed, got_waited)
    want, want_arrived, want_waited = goal_reference.steer(position, heading, goal, ids, goals, headings, rules,
                                                           velocity, speed, waited)
    np.testing.assert_array_equal(arrived, want_arrived)
    np.testing.assert_allclose(got, want, atol=2e-6)
    np.testing.assert_allclose(got_waited, want_waited, atol=1e-6)
    slow = np.hypot(*velocity.T) < 0.4 * speed
    assert ((arrived == goal_kernels.GAVE_UP) & slow & (waited > 1.39)).any(), "agents out of patience give up"
    assert (arrived == goal_kernels.ARRIVED).any() and set(np.unique(arrived)) <= {0, 1, 2}


def random_walls(seed=0, k=25, size=20.0):
    """Random wall segments in a size x size box (from the origin), and the map edges."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(0, size, (k, 2))
    b = a + rng.normal(0, 3.0, (k, 2))
    inner = np.concatenate([a, b], axis=1)
    edges = np.array([(0, 0, size, 0), (size, 0, size, size), (size, size, 0, size), (0, size, 0, 0)], float)
    return Walls(np.concatenate([inner, edges]), 0.0, 0.0, size, size, 1.0, 1.0)


def clear_points(walls, n, radius, seed=0):
    """n points at least ``radius`` (+1 cm) from every wall and 2 radius (+1 cm) from each other."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        p = rng.uniform(0.5, walls.width - 0.5, 2)
        if walls.distance(p[:1], p[1:])[0] >= radius + 0.01 and \
                (not out or np.hypot(*(np.array(out) - p).T).min() >= 2 * radius + 0.01):
            out.append(p)
    return np.array(out)


def test_wall_tests_match_shapely():
    walls = random_walls(seed=1)
    lines = shapely.multilinestrings([[(a, b), (c, d)] for a, b, c, d in walls.segments])
    rng = np.random.default_rng(2)
    p = rng.uniform(0, 20, (400, 2))
    d = rng.normal(0, 0.6, (400, 2)) * rng.choice([0.1, 1.0, 4.0], (400, 1))
    r = rng.uniform(0.1, 0.5, 400)
    got_distance = walls.distance(p[:, 0], p[:, 1])
    want_distance = np.minimum(shapely.distance(shapely.points(p), lines), walls.reach)
    np.testing.assert_allclose(got_distance, want_distance, atol=1e-9)
    for k in range(400):
        got = step_clear(*walls.grid, p[k, 0], p[k, 1], d[k, 0], d[k, 1], r[k])
        path = shapely.LineString([p[k], p[k] + d[k]])
        start = shapely.distance(shapely.Point(p[k]), lines)
        swept = shapely.distance(path, lines)
        if abs(swept - min(r[k], start)) > 1e-7:  # away from the tie, the rule is the sweep against min(r, start)
            assert got == (swept >= min(r[k], start)), (k, swept, start, r[k])
    for _ in range(4):  # segments_d2 against shapely on crossing, touching and apart pairs
        s = rng.uniform(0, 4, 8)
        want = shapely.distance(shapely.LineString([s[:2], s[2:4]]), shapely.LineString([s[4:6], s[6:]]))
        assert math.sqrt(segments_d2(*s)) == pytest.approx(want, abs=1e-9)


def plain_step_clear(walls, x, z, dx, dz, radius):
    """The sweep rule over every wall, with no grid and no shortcut: refused off the map, or when some wall
    comes closer to the path than min(radius, its distance from the start), to the kernel's rounding margin."""
    if not (0.0 <= x - walls.x0 < walls.width and 0.0 <= z - walls.z0 < walls.depth):
        return False
    for ax, az, bx, bz in walls.segments:
        start = point_segment_d2(x, z, ax, az, bx, bz)
        if segments_d2(x, z, x + dx, z + dz, ax, az, bx, bz) < min(radius * radius, start) * (1.0 - 1e-9):
            return False
    return True


@pytest.mark.parametrize("far", [0.0, 1e5])
def test_step_clear_is_the_plain_rule_over_every_wall(far):
    """The grid (and its leaving out of walls too far from the start to touch the sweep) answers as the plain
    rule over all walls: for random steps, and for starts at (r + l)(1 + e) from a wall, stepping l straight at
    it, e within the shortcut's margin and either side of it; also 100 km from the origin."""
    base = random_walls(seed=4)
    walls = Walls(base.segments + far, far, far, base.width, base.depth, 1.0, 1.0)
    rng = np.random.default_rng(5)
    cases = [(far + rng.uniform(0, 20), far + rng.uniform(0, 20), *rng.normal(0, 0.5, 2), rng.uniform(0.1, 0.5))
             for _ in range(300)]
    for s in rng.integers(0, len(walls.segments), 300):
        ax, az, bx, bz = walls.segments[s]
        t, radius, length = rng.uniform(0.1, 0.9), rng.uniform(0.1, 0.5), rng.uniform(0.0, 0.6)
        nx_, nz_ = -(bz - az), bx - ax
        norm = math.hypot(nx_, nz_)
        if norm == 0.0:
            continue
        nx_, nz_ = nx_ / norm, nz_ / norm
        gap = (radius + length) * (1.0 + rng.choice([-1e-6, -1e-9, 0.0, 1e-9, 1e-6, 2e-6, 1e-3]))
        x, z = ax + t * (bx - ax) + gap * nx_, az + t * (bz - az) + gap * nz_
        cases.append((x, z, -length * nx_, -length * nz_, radius))
    answers = set()
    for x, z, dx, dz, radius in cases:
        want = plain_step_clear(walls, x, z, dx, dz, radius)
        assert step_clear(*walls.grid, x, z, dx, dz, radius) == want, (x - far, z - far, dx, dz, radius)
        answers.add(want)
    assert answers == {True, False}


@nb.njit(cache=True)
def _listed_cells(listed, cells):
    out = np.zeros(cells, np.bool_)
    for c in range(cells):
        out[c] = lists_walls(listed, c)
    return out


@pytest.mark.parametrize("size", [7.0, 20.0, 0.4])
def test_the_listed_bitmap_marks_exactly_the_cells_that_list_walls(size):
    """The bitmap the wall tests skip empty cells by holds one bit for each cell, set exactly where the cell's
    list is not empty: on grids whose cell count is not a multiple of 8 (7 x 7), a whole one (20 x 20) and a
    single cell. Walls far from every cell leave cells unlisted; the map's edges list the border."""
    base = random_walls(seed=3, k=6, size=max(size, 1.0))
    walls = Walls(base.segments, 0.0, 0.0, size, size, 1.0, 0.3)
    cells = walls.nz * walls.nx
    assert walls.listed.dtype == np.uint8 and walls.listed.shape == (-(-cells // 8),)
    want = np.diff(walls.starts) > 0
    np.testing.assert_array_equal(_listed_cells(walls.listed, cells), want)
    if cells > 1:
        assert want.any() and not want.all()


@pytest.mark.parametrize("far", [0.0, 1e5])
def test_surely_clear_only_where_the_sweep_is_clear(far):
    """The bitmap's shortcut says clear only where the sweep test says so: for random starts and steps up to its
    span (any direction), near walls and in empty cells, 100 km from the origin (coordinates not exact in
    float32 there), off the grid, NaN, and spans up to and past the grid's reach. It answers a good share of
    the cases (else it would save nothing), and never past the reach, where more than one cell is needed."""
    base = random_walls(seed=6, k=10)
    walls = Walls(base.segments + far, far, far, base.width, base.depth, 1.0, 1.0)
    grid = walls.grid
    rng = np.random.default_rng(8)
    said = 0
    for _ in range(3000):
        x, z = far + rng.uniform(-1.0, 21.0), far + rng.uniform(-1.0, 21.0)
        radius, span = rng.uniform(0.0, 0.5), rng.choice([0.0, 0.05, 0.4, 0.7, 1.0, 1.5]) * rng.uniform(0.5, 1.0)
        angle = rng.uniform(0.0, 2.0 * math.pi)
        dx, dz = span * math.sin(angle), span * math.cos(angle)
        sure = surely_clear(grid.listed, grid.x0, grid.z0, grid.inv, grid.nz, grid.nx, grid.reach, x, z,
                            abs(dx) + abs(dz), radius)
        if sure:
            said += 1
            assert radius + span <= grid.reach
            assert step_clear(*grid, x, z, dx, dz, radius), (x - far, z - far, dx, dz, radius)
            assert plain_step_clear(walls, x, z, dx, dz, radius)
    assert 300 < said < 2700
    for x, z in ((far - 0.5, far + 3.0), (far + 3.0, far + 25.0), (math.nan, far + 3.0)):  # off the grid, NaN
        assert not surely_clear(grid.listed, grid.x0, grid.z0, grid.inv, grid.nz, grid.nx, grid.reach, x, z, 0.0,
                                0.1)


@pytest.mark.parametrize("look_ahead", [1, 3])
def test_avoid_walls_matches_reference(look_ahead):
    walls = random_walls(seed=look_ahead)
    n = 300
    xz = clear_points(walls, n, 0.3, seed=look_ahead)
    position = np.zeros((n, 3), np.float32)
    position[:, 0], position[:, 2] = xz[:, 0], xz[:, 1]
    heading = RNG.uniform(0, 2 * np.pi, n).astype(np.float32)
    speed = RNG.uniform(0.8, 1.8, n).astype(np.float32)
    radius = RNG.uniform(0.2, 0.3, n).astype(np.float32)
    step = np.zeros((n, 3), np.float32)
    got = heading.copy()
    args = (0.1, math.radians(15), 25, 0.4, look_ahead)
    avoid_kernels.avoid_walls(position, got, speed, radius, step, walls.grid, *args)
    want_step = avoid_reference.avoid_walls(position, heading, speed, radius, walls.segments, *args)
    np.testing.assert_array_equal(got, heading)  # the heading is the goals system's
    np.testing.assert_allclose(step, want_step, atol=1e-6)
    planned = np.arctan2(step[:, 0], step[:, 2])
    turned = np.abs(np.angle(np.exp(1j * (planned - heading)))) > 1e-3
    assert turned[np.hypot(step[:, 0], step[:, 2]) > 0].any(), "some agents faced walls and stepped aside"


def test_avoid_walls_with_shared_bearings_matches_reference_across_blocks():
    """Most bearings are a few values (the flow field's 8 moves): the memo of sines and cosines per block of rows
    reuses them, and the steps stay the reference's in every block."""
    walls = random_walls(seed=5)
    n = 2 * avoid_kernels.BLOCK + 77
    xz = np.resize(clear_points(walls, 300, 0.3, seed=5), (n, 2))  # agents apart do not matter here: repeated
    position = np.zeros((n, 3), np.float32)
    position[:, 0], position[:, 2] = xz[:, 0], xz[:, 1]
    heading = RNG.choice(np.arange(8) * np.float32(np.pi / 4), n).astype(np.float32)
    speed = RNG.uniform(0.8, 1.8, n).astype(np.float32)
    radius = RNG.uniform(0.2, 0.3, n).astype(np.float32)
    step = np.zeros((n, 3), np.float32)
    args = (0.1, math.radians(15), 25, 0.4, 3)
    avoid_kernels.avoid_walls(position, heading, speed, radius, step, walls.grid, *args)
    want_step = avoid_reference.avoid_walls(position, heading, speed, radius, walls.segments, *args)
    np.testing.assert_allclose(step, want_step, atol=1e-6)


def test_the_memo_of_sines_gives_the_functions_own_bits():
    """:func:`_sin_cos` against ``math.sin`` and ``math.cos`` compiled alone: repeats, angles that share a memo
    slot (``MEMO / MEMO_SCALE`` rad apart) in turn, negative ones, the hash's range's edges, huge ones, inf and
    NaN (not hashed: ``int()`` of them would be undefined)."""

    @nb.njit
    def plain(a):
        return math.sin(a), math.cos(a)

    period = avoid_kernels.MEMO / avoid_kernels.MEMO_SCALE
    rng = np.random.default_rng(11)
    base = rng.uniform(-7, 7, 6)
    angles = list(rng.choice(base, 200)) + [1.0, 1.0 + period, 1.0, 1.0 + 2 * period, -1.0 - period, -1.0]
    edge = avoid_kernels.MEMO_RANGE
    angles += [edge, -edge, np.nextafter(edge, 0), -np.nextafter(edge, 0), 1e30, -1e30, np.inf, -np.inf, np.nan,
               0.0, -0.0, 0.0, 5e-324, -5e-324]
    memo = np.full((avoid_kernels.MEMO, 3), np.nan)
    for a in angles:
        got, want = np.array(avoid_kernels._sin_cos(memo, a)), np.array(plain(a))
        assert np.array_equal(got.view(np.int64), want.view(np.int64)), a  # bits: -0.0 is not 0.0


def grid_for_test(walls, cell=1.0, tile=8.0):
    hm = Heightmap(np.zeros((int(walls.depth / 0.5), int(walls.width / 0.5)), np.float32), walls.x0, walls.z0, 0.5)
    return CollisionGrid.covering(hm, cell, tile=tile)


def cell_list(grid, order, starts=None):
    """The grid's cell list over the rows of ``order`` (and ``starts``, else the grid's)."""
    return grid.cells(0)._replace(order=order, starts=grid.starts if starts is None else starts)


def cells_of(grid, position):
    """Each row's cell (row, column), independently of the kernels (off the grid: the nearest edge cell)."""
    i = np.clip(((position[:, 2] - grid.z0) / grid.cell).astype(int), 0, grid.nz - 1)
    j = np.clip(((position[:, 0] - grid.x0) / grid.cell).astype(int), 0, grid.nx - 1)
    return i, j


def processing_order(grid, position, keys_reverse):
    """The step resolution's order, independently: rows by (tile's rank: colour, then row-major; cell in its tile,
    row-major; row), reversed within a tile."""
    i, j = cells_of(grid, position)
    cpt, ntx = grid.cpt, grid.ntx
    tile = (i // cpt) * ntx + j // cpt
    colour = (i // cpt % 2) * 2 + (j // cpt) % 2
    rank = colour * grid.ntz * ntx + tile  # colour first, then row-major
    key = rank * cpt * cpt + (i % cpt) * cpt + j % cpt
    order = np.lexsort((np.arange(len(position)), key))
    if keys_reverse:
        order = np.concatenate([order[rank[order] == t][::-1] for t in np.unique(rank)])
    return order


@pytest.mark.parametrize("cap", [0, -3, 2.5])
def test_a_collision_grid_that_would_weigh_no_neighbour_is_refused_by_name(cap):
    """max_neighbours sizes the steering's scratch (an empty one would be read out of bounds): at least 1."""
    with pytest.raises(InvalidValueError, match="max_neighbours must be an integer >= 1"):
        CollisionGrid(0.0, 0.0, 1.0, 20, 20, max_neighbours=cap)
    assert CollisionGrid(0.0, 0.0, np.float32(1.0), 20, 20, max_neighbours=np.int64(16)).max_neighbours == 16


@pytest.mark.parametrize("cell", [0.0, -1.0, math.nan, math.inf, "2"])
def test_a_collision_grid_cell_that_is_not_a_positive_length_is_refused_by_name(cell):
    """Before it divides the map by it (a cell of 0 once raised ZeroDivisionError from the plugin's build)."""
    hm = Heightmap(np.zeros((8, 8), np.float32), 0.0, 0.0, 0.5)
    with pytest.raises(InvalidValueError, match="collision grid needs cell > 0"):
        CollisionGrid.covering(hm, cell)
    world = World(seed=0)
    with pytest.raises(InvalidValueError, match="collision grid needs cell > 0"):
        world.add_plugin(NavigationPlugin(city=make_city(seed=0, size=60.0), grid_cell=cell))


def test_index_arrays_that_would_overflow_int32_are_refused_before_anything_changes(monkeypatch):
    """The cell lists' indices are int32: a collision grid of 2^31 cells, a crowd of 2^31 rows and a wall grid
    listing 2^31 walls are refused by name before anything is allocated, and a refused fit leaves the grid as it
    was; tiles of any size are fine (the cell list does not depend on them)."""
    with pytest.raises(InvalidValueError, match="collision grid of 4,000,000,000 cells"):
        CollisionGrid(0.0, 0.0, 0.01, 40_000, 100_000, tile=8.0)
    grid = CollisionGrid(0.0, 0.0, 1.0, 20, 20)
    layout = (grid.cpt, grid.tile, grid.starts.copy(), grid.order.copy())
    with pytest.raises(InvalidValueError, match="at most 2\\^31 - 1 rows"):
        grid.fit(2**31, 0.0)
    assert grid.starts.dtype == grid.order.dtype == INDEX == np.int32
    assert (grid.cpt, grid.tile) == layout[:2], "the refused fit changed nothing"
    np.testing.assert_array_equal(grid.starts, layout[2])
    np.testing.assert_array_equal(grid.order, layout[3])
    grid.fit(10, 49_999.0)  # a tile of 50 km: the whole grid one tile, the cell list as it was
    assert (grid.ntz, grid.ntx) == (1, 1) and len(grid.starts) == 20 * 20 + 1
    import engine.city.walls as walls_module

    walls = random_walls(seed=1, k=4, size=10.0)
    assert walls.starts.dtype == walls.items.dtype == np.int32
    monkeypatch.setattr(walls_module, "MAX_LISTED", len(walls.items) - 1)
    with pytest.raises(InvalidValueError, match="would list .* walls in its cells"):
        random_walls(seed=1, k=4, size=10.0)


def test_register_refuses_arrays_of_the_wrong_size_before_the_kernel():
    """A starts array not of nz * nx + 1, or keys / order not of one per row, would be written out of bounds by
    the counting sort: refused by name, nothing written."""
    grid = grid_for_test(random_walls(), 1.0)
    position = np.zeros((5, 3), np.float32)
    good = np.empty(5, INDEX)
    for keys, order, starts in ((good, good.copy(), grid.starts[:-1].copy()), (np.empty(4, INDEX), good, grid.starts),
                                (good, np.empty(6, INDEX), grid.starts)):
        before = starts.copy()
        with pytest.raises(InvalidValueError, match="register needs keys and order of 5 rows"):
            grid_kernels.register(position, cell_list(grid, order, starts), keys)
        np.testing.assert_array_equal(starts, before)


@pytest.mark.parametrize("sort", ["_register_serial", "_register_parallel"])  # register picks one by grid size
@pytest.mark.parametrize("cell", [1.0, 40.0])  # hundreds of cells (many chunks of the parallel sums), and one
def test_register_puts_every_row_in_its_cell(cell, sort):
    grid = grid_for_test(random_walls(), cell)
    for n in (0, 1, 500):
        position = np.zeros((n, 3), np.float32)
        position[:, 0], position[:, 2] = RNG.uniform(-3, 23, n), RNG.uniform(-3, 23, n)  # some off the grid
        if n:
            position[0] = [np.nan, 0, np.inf]
        keys, order = np.empty(n, INDEX), np.empty(n, INDEX)
        grid.starts[:] = -7  # whatever the last step left: overwritten
        cells = cell_list(grid, order)
        getattr(grid_kernels, sort)(position, cells.x0, cells.z0, cells.inv, cells.nz, cells.nx, keys, grid.starts, order)
        assert sorted(order.tolist()) == list(range(n))
        np.testing.assert_array_equal(grid.starts, np.searchsorted(np.sort(keys), np.arange(len(grid.starts))))
        for k in np.flatnonzero(np.diff(grid.starts)):
            assert (keys[order[grid.starts[k]:grid.starts[k + 1]]] == k).all()
        finite = np.isfinite(position).all(axis=1)
        i, j = cells_of(grid, position[finite])
        want = np.lexsort((np.arange(int(finite.sum())), i * grid.nx + j))  # by row-major cell, then by row
        np.testing.assert_array_equal(np.flatnonzero(finite)[want], order[np.isin(order, np.flatnonzero(finite))])


def steer_scene(seed, n=60, size=20.0):
    """Sparse agents among random walls (fewer neighbours than the cap) in a ``size`` m box, moving and with
    planned steps."""
    walls = random_walls(seed=seed, k=10, size=size)
    xz = clear_points(walls, n, 0.3, seed=seed)
    position = np.zeros((n, 3), np.float32)
    position[:, 0], position[:, 2] = xz[:, 0], xz[:, 1]
    rng = np.random.default_rng(seed)
    angle = rng.uniform(0, 2 * np.pi, n)
    step = np.zeros((n, 3), np.float32)
    step[:, 0], step[:, 2] = 0.045 * np.sin(angle), 0.045 * np.cos(angle)
    step[::7] = 0.0
    velocity = (rng.normal(0, 1.0, (n, 2))).astype(np.float32)
    radius = rng.uniform(0.2, 0.3, n).astype(np.float32)
    return walls, position, step, velocity, radius


def two_goal_field(walls):
    """Distances (2, nz, nx) to two corners of the walls' box on 0.5 m cells, and the reference's lookup."""
    nz, nx = int(walls.depth / 0.5), int(walls.width / 0.5)
    gz, gx = np.meshgrid(np.arange(nz) * 0.5 + 0.25, np.arange(nx) * 0.5 + 0.25, indexing="ij")
    far = walls.width - 2
    distance = np.stack([np.hypot(gx - 2, gz - far), np.hypot(gx - far, gz - 2)]).astype(np.float32)

    def field(g, x, z):
        i, j = math.floor(z / 0.5), math.floor(x / 0.5)
        return float(distance[g, i, j]) if 0 <= i < nz and 0 <= j < nx else math.inf

    return distance, field


def steer_both(walls, position, velocity, planned, radius, steering, kept, phase, every=2, max_neighbours=64,
               relax=1.0, cell=1.0, settings=None):
    """One steering step by the kernel (``steering`` updated in place, on a grid of ``cell`` m) and by the
    reference (from ``kept``): (kernel's steps, reference's steps, reference's kept choices)."""
    settings = settings or NavigationSettings()
    grid = grid_for_test(walls, cell)
    n = len(position)
    goal = np.zeros(n, np.int32)
    goal[n // 2:] = 1
    distance, field = two_goal_field(walls)
    keys, order = np.empty(n, INDEX), np.empty(n, INDEX)
    cells = cell_list(grid, order)
    grid_kernels.register(position, cells, keys)
    wall_sight = walls.reach - float(radius.max())
    ids = np.arange(n, dtype=np.int64) + 1000
    got = planned.copy()
    rules = grid_kernels.SteerRules(settings.sight, settings.headway, settings.repulsion, settings.passing,
                                    settings.look_behind, wall_sight, max_neighbours, grid.free_time, every, phase,
                                    relax, settings.keep_right)
    grid_kernels.steer(position, velocity, got, radius, float(radius.max()), cells, walls.grid,
                       grid_kernels.GoalField(goal, distance, 0.0, 0.0, 2.0), rules, grid.angles, grid.sides,
                       steering, ids, 1 / 30)
    want, kept = inter_reference.steer(position, velocity, planned, radius, goal, field, walls.segments,
                                       1 / 30, settings, grid.angles, grid.sides, wall_sight, grid.free_time,
                                       kept, ids, every, phase, max_neighbours, relax)
    return got, want, kept


@pytest.mark.parametrize("cell, keep_right", [(1.0, None), (2.0, None), (1.0, 0.0), (2.0, -2.0)])
def test_steer_matches_reference(cell, keep_right):
    """The kernel against the agent-by-agent reference, with the default keeping to the right, none, and the
    strongest keeping to the left."""
    settings = NavigationSettings() if keep_right is None else NavigationSettings(keep_right=keep_right)
    for seed in (3, 4):
        walls, position, step, velocity, radius = steer_scene(seed)
        n = len(position)
        ids = np.arange(n, dtype=np.int64) + 1000
        steering = np.zeros((n, 3), np.float32)
        kept = None
        planned = step.copy()
        for phase in (0, 1):  # every other agent looks round; then the others, the first half keeping its look
            got, want, kept = steer_both(walls, position, velocity, planned, radius, steering, kept, phase,
                                         cell=cell, settings=settings)
            np.testing.assert_allclose(got, want, atol=2e-5)
            np.testing.assert_allclose(steering, kept, atol=2e-5)
            assert (np.abs(got - planned) > 1e-4).any(), "some steps were turned or slowed"
            planned[:, [0, 2]] = planned[:, [2, 0]] * [1, -1]  # new plans (turned a quarter): the kept turn applies
        looked = (ids % 2 == 0) & (np.abs(step[:, [0, 2]]).sum(axis=1) > 0)
        assert (steering[looked, :2] != 0).any(axis=1).mean() > 0.5, "most choices are kept"
        slowed = looked & (steering[:, 2] < 0.045 * 30 - 1e-3)  # walking slower than planned: kept too
        assert (steering[slowed, :2] != 0).any(axis=1).any(), "a walker slowed by the crowd keeps its look too"


@pytest.mark.parametrize("scene", ["sparse", "dense", "meeting"])
def test_steering_is_the_same_on_any_cell_size(scene):
    """Who is seen is a rule on the neighbours' places (within sight, not more than ``look_behind`` behind), not on
    their cells, and a full list keeps the nearest: the steps and kept looks are the same on cells of 0.5, 1, 2
    and 3.5 m (to the rounding of the push-apart sums, which follow the order the cells are read in); the
    reference agrees on each. Keeping right counts everyone seen coming at me, also beyond the 3 x 3 cells where
    those alone fill the list, so it is the same too in a queue that sees people coming from beyond its nearest
    16 (``meeting``: counted only among the neighbours read, as it once was, 8 of its steps differed on 1 and 2 m
    cells)."""
    scenes = {"sparse": lambda: steer_scene(3), "dense": lambda: dense_scene(queue=True),
              "meeting": queue_meeting_scene}
    walls, position, step, velocity, radius = scenes[scene]()
    runs = []
    for cell in (0.5, 1.0, 2.0, 3.5):
        steering = np.zeros((len(position), 3), np.float32)
        got, want, _ = steer_both(walls, position, velocity, step, radius, steering, None, 0, every=1,
                                  max_neighbours=16, cell=cell)
        np.testing.assert_allclose(got, want, atol=2e-5)
        runs.append((got, steering))
    for got, steering in runs[1:]:
        np.testing.assert_allclose(got, runs[0][0], rtol=0, atol=1e-6)
        np.testing.assert_allclose(steering, runs[0][1], rtol=0, atol=1e-6)
    assert (np.abs(runs[0][0] - step) > 1e-4).any(), "the crowd changes some steps"


@pytest.mark.parametrize("behind, look_behind, seen", [(0.8, 1.0, True), (1.2, 1.0, False), (1.2, 1.5, True),
                                                        (0.3, 0.0, True)])
def test_a_neighbour_further_behind_than_look_behind_is_not_seen(behind, look_behind, seen):
    """One coming fast from behind me along my way: within ``look_behind`` (along my plan) it changes my step, as
    in the reference; further behind I walk as planned (people look ahead; the one behind is its own to avoid).
    One overlapping me (0.3 m apart, radii 0.25) pushes me whatever ``look_behind``, 0 included."""
    walls = random_walls(seed=0, k=0, size=20.0)
    position = np.zeros((2, 3), np.float32)
    position[:, 0], position[:, 2] = [10.25, 10.25 - behind], 10.25
    planned = np.zeros((2, 3), np.float32)
    planned[0, 0] = 0.045  # I walk along +x at 1.35 m/s; it has no plan (not steered)
    velocity = np.zeros((2, 2), np.float32)
    velocity[1, 0] = 6.0  # it comes at me from behind, fast
    radius = np.full(2, 0.25, np.float32)
    none = np.zeros((0, 3), np.float32)
    got, want, _ = steer_both(walls, position, velocity, planned, radius, none, None, 0, every=1,
                              settings=NavigationSettings(look_behind=look_behind))
    np.testing.assert_allclose(got, want, atol=2e-5)
    if seen:
        assert np.abs(got[0] - planned[0]).max() > 1e-3, "the one close behind changes my step"
    else:
        np.testing.assert_array_equal(got[0], planned[0])


def dense_scene(queue, seed=11):
    """100 agents of radius 0.2 at 4 persons/m^2 in a 6 m box, planned steps at 1.35 m/s and velocities: headed
    anywhere (``queue`` False), or one way within 30 degrees, a fifth the other way (True)."""
    walls = random_walls(seed=0, k=0, size=6.0)
    rng = np.random.default_rng(seed)
    xz = clear_points(walls, 100, 0.2, seed=seed)
    n = len(xz)
    position = np.zeros((n, 3), np.float32)
    position[:, 0], position[:, 2] = xz[:, 0], xz[:, 1]
    if queue:
        angle = rng.uniform(-0.5, 0.5, n) + np.where(np.arange(n) % 5 == 0, np.pi, 0.0)
        velocity = np.stack([np.sin(angle), np.cos(angle)], axis=1) * rng.uniform(0.1, 1.0, (n, 1))
    else:
        angle = rng.uniform(0, 2 * np.pi, n)
        velocity = rng.normal(0, 0.5, (n, 2))
    step = np.zeros((n, 3), np.float32)
    step[:, 0], step[:, 2] = 0.045 * np.sin(angle), 0.045 * np.cos(angle)
    return walls, position, step, velocity.astype(np.float32), np.full(n, 0.2, np.float32)


def queue_meeting_scene(seed=5):
    """A queue of 100 (radius 0.2, 4 persons/m^2, on a jittered 0.5 m lattice 2-7 m along x) walking +x meets 12
    coming at it at 1.3 m/s 2.2-2.9 m ahead of its front: most in the queue see some of them, and their nearest 16
    are their own queue."""
    walls = random_walls(seed=0, k=0, size=12.0)
    rng = np.random.default_rng(seed)
    gx, gz = np.meshgrid(np.arange(10) * 0.5 + 2.25, np.arange(10) * 0.5 + 3.75)
    queue = np.stack([gx.ravel(), gz.ravel()], axis=1) + rng.uniform(-0.04, 0.04, (100, 2))
    coming = np.stack([np.repeat([9.0, 9.6], 6), np.tile(np.arange(6) * 0.8 + 4.0, 2)], axis=1)
    xz = np.concatenate([queue, coming])
    n = len(xz)
    position = np.zeros((n, 3), np.float32)
    position[:, 0], position[:, 2] = xz[:, 0], xz[:, 1]
    velocity = np.zeros((n, 2), np.float32)
    velocity[:100, 0] = rng.uniform(0.3, 1.0, 100)
    velocity[100:, 0] = -1.3
    step = np.zeros((n, 3), np.float32)
    step[:100, 0], step[100:, 0] = 0.045, -0.045
    return walls, position, step, velocity, np.full(n, 0.2, np.float32)


@pytest.mark.parametrize("me, other, axis", [(5.9, 9.4, 0), (5.1, 1.6, 0), (10.9, 14.4, 2)])
def test_steer_sees_a_neighbour_at_the_edge_of_sight(me, other, axis):
    """A neighbour just within sight + r_i + r_j (3.5 m) lies in the last column (or row) of cells the kernel
    reads, four cells off mine: it is seen, as the reference sees it, and it changes my step (coming at me fast);
    a centimetre further it is out of sight and I walk as planned. Ahead along +x, along -x and along +z."""
    walls = random_walls(seed=0, k=0, size=20.0)
    position = np.full((2, 3), 10.25, np.float32)
    position[:, 1] = 0.0
    position[0, axis], position[1, axis] = me, other
    toward = math.copysign(1.0, other - me)
    planned = np.zeros((2, 3), np.float32)
    planned[0, axis] = 0.045 * toward  # I walk towards it at 1.35 m/s; it has no plan (its step is not steered)
    velocity = np.zeros((2, 2), np.float32)
    velocity[1, 0 if axis == 0 else 1] = -6.0 * toward  # it comes at me fast: met within sight
    radius = np.full(2, 0.25, np.float32)
    none = np.zeros((0, 3), np.float32)
    assert int(math.floor(other)) - int(math.floor(me)) == 4 * toward, "the neighbour is four cells off mine"
    seen, want, _ = steer_both(walls, position, velocity, planned, radius, none, None, 0, every=1)
    np.testing.assert_allclose(seen, want, atol=2e-5)
    assert np.abs(seen[0] - planned[0]).max() > 1e-3, "the neighbour at the edge of sight changes my step"
    position[1, axis] += np.float32(0.01 * toward)
    unseen, want, _ = steer_both(walls, position, velocity, planned, radius, none, None, 0, every=1)
    np.testing.assert_allclose(unseen, want, atol=2e-5)
    np.testing.assert_array_equal(unseen[0], planned[0])


@pytest.mark.parametrize("coming", [True, False])
def test_steer_weighs_a_nearer_neighbour_beyond_a_full_block_of_cells(coming):
    """On 2 m cells, standing 5 cm inside my cell's corner, the 3 x 3 block round it holds 17 others (more than
    the cap of 16) 2.6-3.4 m off to my left (none more than 1 m behind: all seen), while one just outside the block,
    2.25 m ahead, comes at me fast: it is
    nearer than the furthest held, so it is weighed (as the reference, which weighs the nearest 16 of all seen, does)
    and I give way; the kernel once kept the block's 16 when the block alone filled the list and walked into it.
    Without it (``coming`` False) the way ahead is free and I walk as planned."""
    walls = random_walls(seed=0, k=0, size=20.0)
    me = np.array([10.05, 10.05])
    arcs = [(2.6, np.linspace(68, 140, 6)), (3.0, np.linspace(71, 131, 6)), (3.4, np.linspace(73, 126, 5))]
    aside = [me + r * np.stack([np.cos(np.radians(a)), np.sin(np.radians(a))], axis=1) for r, a in arcs]
    xz = np.concatenate([[me], *aside] + ([[me - [2.25, 0.0]]] if coming else []))
    n = len(xz)
    position = np.zeros((n, 3), np.float32)
    position[:, 0], position[:, 2] = xz[:, 0], xz[:, 1]
    block = ((position[:, [0, 2]] >= 8.0) & (position[:, [0, 2]] < 14.0)).all(axis=1)
    assert block[1:18].all() and not block[18:].any(), "17 in my 3 x 3 block of 2 m cells, the one coming outside"
    assert (position[1:18, 0] - me[0] < NavigationSettings().look_behind).all(), "none of the 17 is out of sight"
    planned = np.zeros((n, 3), np.float32)
    planned[0, 0] = -0.045  # I walk along -x, towards the one coming; the others have no plan (not steered)
    velocity = np.zeros((n, 2), np.float32)
    velocity[18:, 0] = 6.0
    radius = np.full(n, 0.25, np.float32)
    none = np.zeros((0, 3), np.float32)
    got, want, _ = steer_both(walls, position, velocity, planned, radius, none, None, 0, every=1, max_neighbours=16,
                              cell=2.0)
    np.testing.assert_allclose(got, want, atol=2e-5)
    if coming:
        assert np.abs(got[0] - planned[0]).max() > 1e-3, "the nearer one beyond the block changes my step"
    else:
        np.testing.assert_array_equal(got[0], planned[0])


def test_steer_in_a_dense_crowd_weighs_the_nearest_neighbours():
    """4 persons/m^2 (about 36 in a 3 x 3 block of 1 m cells, the cap 16): the kernel keeps the nearest 16, as
    the reference does, so the ones touching are never left out (the first 16 read, as it once kept, fail this).
    Without keeping right: in this crowd the custom takes both to the same choices, and the cap would not bite."""
    walls, position, step, velocity, radius = dense_scene(queue=False)
    none = np.zeros((0, 3), np.float32)
    plain = NavigationSettings(keep_right=0.0)
    got, want, _ = steer_both(walls, position, velocity, step, radius, none, None, 0, every=1, max_neighbours=16,
                              settings=plain)
    np.testing.assert_allclose(got, want, atol=2e-5)
    unlimited = steer_both(walls, position, velocity, step, radius, none, None, 0, every=1, max_neighbours=200,
                           settings=plain)[0]
    assert np.abs(unlimited - got).max() > 1e-4, "the cap bites here (else this would test nothing)"


def test_steer_speeds_up_gradually_in_a_queue():
    """From last speeds of 0 .. v0 a step walking on in a queue (more going my way than coming at me within 1 m)
    speeds up by at most ``relax`` of the way to v0, as the reference does; slowing down and side-steps at once.
    Without keeping right: in this hand-made queue, where a fifth walk the other way, the custom sends blocked
    walkers stepping aside to their right (8abd10b), leaving too few walking on to test the delay on."""
    walls, position, step, velocity, radius = dense_scene(queue=True)
    plain = NavigationSettings(keep_right=0.0)
    n, v0 = len(position), 0.045 * 30
    xz = position[:, [0, 2]].astype(np.float64)
    d = xz[None, :, :] - xz[:, None, :]
    close = (np.hypot(d[..., 0], d[..., 1]) < 1.0) & ~np.eye(n, dtype=bool)
    stream = (close * np.sign(step[:, [0, 2]] @ velocity.T)).sum(axis=1)  # going my way less coming at me
    assert (stream >= grid_kernels.STREAM).mean() > 0.5
    rng = np.random.default_rng(5)
    start = np.where(np.arange(n) % 2 == 0, rng.uniform(0.0, 0.2, n), rng.uniform(0.0, v0, n))  # half nearly still
    for relax in (1.0, 0.1):
        steering = np.zeros((n, 3), np.float32)
        steering[:, 2] = start
        last = steering[:, 2].copy()
        got, want, kept = steer_both(walls, position, velocity, step, radius, steering, steering.copy(), 0,
                                     every=1, max_neighbours=16, relax=relax, settings=plain)
        np.testing.assert_allclose(got, want, atol=2e-5)
        np.testing.assert_allclose(steering, kept, atol=2e-5)
        speed = np.hypot(got[:, 0], got[:, 2]) * 30
        turn = (got[:, 0] * step[:, 0] + got[:, 2] * step[:, 2]) / np.maximum(speed / 30 * 0.045, 1e-12)
        on = (turn > grid_kernels.WALK_ON) & (stream >= grid_kernels.STREAM)  # walking on in the queue
        assert on.sum() >= 20 and (speed[on] <= np.maximum(last + (v0 - last) * relax, v0 / 2)[on] + 1e-4).all()
        if relax == 1.0:
            free = speed
    assert (speed < free - 0.05).sum() >= 3, "the delay bites here (else this would test nothing)"


def test_a_kept_look_speeds_up_by_the_share_of_every_step_since_it():
    """Looking round every 3 steps, a queue must still speed up at the relaxation's pace: at a look after a kept
    one (3 steps before) a walker may gain 1 - (1 - relax)^3 of the way to v0, not the one step's ``relax`` (which
    made a queue three times slower than its tau); after a look that was not kept (the step before), ``relax``.
    The kernel agrees with the reference on both; each third of the agents looks at one of the three phases.
    Without keeping right: this queue has walkers coming the other way, and the custom's turns leave too few
    walking on within WALK_ON of the plan after a kept look to test (9 of the 10 asked; its own tests:
    tests/test_lanes.py)."""
    walls, position, step, velocity, radius = dense_scene(queue=True)
    n, v0, relax, every = len(position), 0.045 * 30, 0.3, 3
    xz = position[:, [0, 2]].astype(np.float64)
    d = xz[None, :, :] - xz[:, None, :]
    close = (np.hypot(d[..., 0], d[..., 1]) < 1.0) & ~np.eye(n, dtype=bool)
    stream = (close * np.sign(step[:, [0, 2]] @ velocity.T)).sum(axis=1)
    ids = np.arange(n, dtype=np.int64) + 1000
    last = np.random.default_rng(5).uniform(0.0, 0.2, n).astype(np.float32)
    walking_on, faster = {}, {}
    for kept_before in (True, False):
        walking_on[kept_before], faster[kept_before] = 0, 0
        for phase in range(every):
            steering = np.zeros((n, 3), np.float32)
            steering[:, 0] = 1.0 if kept_before else 0.0  # kept: straight on, at the last speed
            steering[:, 2] = last
            got, want, kept = steer_both(walls, position, velocity, step, radius, steering, steering.copy(), phase,
                                         every=every, max_neighbours=16, relax=relax,
                                         settings=NavigationSettings(keep_right=0.0))
            np.testing.assert_allclose(got, want, atol=2e-5)
            np.testing.assert_allclose(steering, kept, atol=2e-5)
            speed = np.hypot(got[:, 0], got[:, 2]) * 30
            turn = (got[:, 0] * step[:, 0] + got[:, 2] * step[:, 2]) / np.maximum(speed / 30 * 0.045, 1e-12)
            looks = ((ids + phase) % every == 0) | (not kept_before)
            steady = (kept[:, :2] != 0).any(axis=1)  # neither blocked (a half-pace step aside) nor pushed apart
            on = looks & steady & (turn > grid_kernels.WALK_ON) & (stream >= grid_kernels.STREAM)
            share = 1.0 - (1.0 - relax) ** every if kept_before else relax
            assert (speed[on] <= (last + (v0 - last) * share)[on] + 1e-4).all()
            walking_on[kept_before] += on.sum()
            faster[kept_before] += (speed[on] > (last + (v0 - last) * relax)[on] + 1e-3).sum()
    assert walking_on[True] >= 10 and walking_on[False] >= 10, walking_on
    assert faster[True] >= 2, "after a kept look walkers gain more than one step's share (the old rule: none)"
    assert faster[False] == 0


def test_the_cells_ahead_of_an_agent_are_one_run_found_as_the_per_cell_test_finds_them():
    """The steering takes a grid row's cells not wholly behind the agent as one run, found by bisection; it must
    pick exactly the cells the per-cell test picks, for any heading (straight along the row, across it, and
    exactly at the row's normal, where the test is the same for every cell), far from the origin too."""
    rng = np.random.default_rng(7)
    headings = np.concatenate([rng.uniform(-math.pi, math.pi, 400), [0.0, math.pi / 2, -math.pi / 2, math.pi]])
    for h in headings:
        ex, ez = math.sin(h), math.cos(h)
        cell, gx0 = rng.choice([0.5, 1.0, 2.0]), rng.choice([0.0, -1.0e5 - 0.3])
        lo = int(rng.integers(0, 20))
        hi = lo + int(rng.integers(0, 17))
        x = gx0 + rng.uniform(lo - 2, hi + 3) * cell
        rz, least = rng.uniform(-4, 4) * abs(ez), -rng.uniform(0.5, 2.0)
        want = [j for j in range(lo, hi + 1) if not (((j + 0.5) * cell + gx0 - x) * ex + rz < least)]
        a, b = grid_kernels._ahead_run(lo, hi, cell, gx0, x, ex, rz, least)
        assert list(range(a, b + 1)) == want, (h, lo, hi)

@pytest.mark.parametrize("case", ["random", "one cell", "empty", "few rows", "one heavy row", "sparse", "odd"])
def test_tile_bands_follow_the_rule_and_start_on_even_rows_two_high(case):
    """tile_bands against the plain rule (reference) and its promises: bounds from 0 to ntz, every band but the
    grid's last starting and ending on an even row of tiles, two rows or more each (one band below four rows),
    at most ``pieces``; on seeded counts and on everyone in one cell, nobody (one band), too few rows, one row
    of tiles holding nearly all, a few agents far apart and an odd number of rows of tiles."""
    rng = np.random.default_rng(23)
    cpt, ntz, nx, pieces = 3, 12, 5, 4
    nz = cpt * ntz - 1  # the last row of tiles cut short by the grid's edge
    if case == "few rows":
        ntz, nz = 3, 3 * cpt
    if case == "odd":
        ntz, nz = 11, 11 * cpt
    counts = rng.integers(0, 4, (nz, nx))
    if case == "one cell":
        counts[:] = 0
        counts[17, 2] = 1000
    elif case == "empty":
        counts[:] = 0
    elif case == "one heavy row":
        counts[20] += 300
    elif case == "sparse":
        counts[:] = 0
        counts[[1, 16, 33], 0] = 1
    starts = np.concatenate([[0], np.cumsum(counts)]).astype(INDEX)
    got = grid_kernels.tile_bands(starts, nz, nx, cpt, ntz, pieces)
    per_row = np.add.reduceat(counts.sum(axis=1), np.arange(0, nz, cpt))
    np.testing.assert_array_equal(got, inter_reference.tile_bands(per_row, pieces))
    assert got[0] == 0 and got[-1] == ntz and 1 <= len(got) - 1 <= pieces
    assert (got[1:-1] % 2 == 0).all() and (np.diff(got) >= 2).all() or len(got) == 2, got
    if case in ("empty", "few rows"):
        assert len(got) == 2
    if case == "random":
        assert len(got) - 1 == pieces
    visits, at = grid_kernels.band_visits(got, ntz)  # the bands' schedule keeps the colours' order
    m = len(got) - 1
    when = {}  # row of tiles: (phase, band, place in the band's visits)
    for k in range(2 * m):
        for place, t in enumerate(visits[at[k]:at[k + 1]]):
            when[int(t)] = (k // m, k % m, place)
    assert sorted(when) == list(range(ntz)) and len(visits) == ntz, "every row of tiles once"
    for t in range(ntz - 1):  # adjacent rows: the even one (colours 0 and 1) before the odd one (2 and 3)
        even, odd = (when[t], when[t + 1]) if t % 2 == 0 else (when[t + 1], when[t])
        assert even[0] < odd[0] or (even[0] == odd[0] and even[1] == odd[1] and even[2] < odd[2]), (t, when)
    for a in when:  # rows at work together (one phase, two bands) are never adjacent
        for c in when:
            if when[a][0] == when[c][0] and when[a][1] != when[c][1]:
                assert abs(a - c) >= 2, (a, c)


@pytest.mark.parametrize("size, tile, pieces", [(20.0, 8.0, 2), (20.0, 4.0, 2), (32.0, 4.0, 3)])  # 1, 2, 3 bands
@pytest.mark.parametrize("shift", [0.0, 1.0e5 - 0.3])  # 100 km away the float32 end points round by millimetres
def test_resolve_matches_reference_and_leaves_no_overlap(shift, size, tile, pieces):
    """The kernel gives the serial reference's steps in the colours' order bit for bit, on one band of tiles or
    several (so the bands' sweep keeps that order and bands never interact), either way round."""
    for reverse in (False, True):
        walls, position, step, _, radius = steer_scene(5, n=200 if size == 20.0 else 400, size=size)
        step *= 8.0  # long steps: many conflicts
        if shift:
            walls = Walls(walls.segments + shift, walls.x0 + shift, walls.z0 + shift, walls.width, walls.depth,
                          walls.cell, walls.reach)
            position[:, [0, 2]] += np.float32(shift)
        grid = grid_for_test(walls, cell=0.5, tile=tile)  # 3, 5 or 8 rows of tiles
        n = len(position)
        keys, order, done = np.empty(n, INDEX), np.empty(n, INDEX), np.empty(n, np.uint8)
        cells = cell_list(grid, order)
        grid_kernels.register(position, cells, keys)
        got = step.copy()
        reach = 2 * float(radius.max()) + 2 * 0.36 + 1e-3
        bands = grid_kernels.tile_bands(cells.starts, grid.nz, grid.nx, grid.cpt, grid.ntz, pieces)
        i, _ = cells_of(grid, position)
        np.testing.assert_array_equal(bands, inter_reference.tile_bands(np.bincount(i // grid.cpt,
                                                                                    minlength=grid.ntz), pieces))
        assert (len(bands) > 2) == (pieces > 1 and grid.ntz >= 4), bands  # several bands where there can be
        cancelled = grid_kernels.resolve(position, got, radius, done, cells, grid.tiling, bands, reach, walls.grid,
                                         grid.sidestep, reverse)
        want, want_cancelled = inter_reference.resolve(position, step, radius, walls.segments, grid.sidestep,
                                                       processing_order(grid, position, reverse))
        np.testing.assert_array_equal(got, want)
        assert cancelled == want_cancelled
        assert done.all()
        end = (position[:, [0, 2]] + got[:, [0, 2]]).astype(np.float64)
        pairs, _ = neighbour_pairs(end[:, 0], end[:, 1], radius.astype(np.float64), 0.6)
        assert pairs == 0
        assert (walls.distance(end[:, 0], end[:, 1]) >= radius - 1e-6).all()
        assert (got != step).any()


@pytest.mark.parametrize("per_template", [False, True])
def test_walk_matches_reference(per_template):
    hm = random_heightmap(seed=7)
    position, _, _ = agents_on(hm, 300, seed=7)
    position[:, 1] = np.nan_to_num(position[:, 1], posinf=0)
    step = RNG.normal(scale=0.3, size=(300, 3)).astype(np.float32)
    step[:, 1] = 0
    phase = RNG.uniform(0, 1, 300).astype(np.float32)
    velocity = RNG.normal(size=(300, 2)).astype(np.float32)
    inv = np.array([1 / 1.3, 1 / 1.6, 0.0]) if per_template else np.array([1 / 1.3])
    template = RNG.integers(-1, 4, 300).astype(np.int32) if per_template else np.zeros(0, np.int32)  # -1, 3: first
    for dt in (0.1, 0.0):
        got_pos, moved, got_phase, got_v = position.copy(), np.zeros(300, np.float32), phase.copy(), velocity.copy()
        walk_kernels.walk(got_pos, step, moved, got_v, got_phase, hm.grid, inv, template, 0.5, dt, 0.5)
        want_pos, want_moved, want_v, want_phase = walk_reference.walk(position, step, phase, hm, inv, 0.5, dt,
                                                                       velocity, 0.5,
                                                                       template if per_template else None)
        np.testing.assert_allclose(got_pos, want_pos, atol=1e-6)
        np.testing.assert_allclose(moved, want_moved, rtol=1e-6)
        np.testing.assert_allclose(got_v, want_v, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(got_phase, want_phase, atol=1e-6)
        assert ((got_phase >= 0) & (got_phase < 1)).all()
        if per_template:
            assert (got_phase[template == 2] == phase[template == 2]).all(), "no walk cycle: the phase stands"
    tall = np.abs(hm.sample(got_pos[:, 0], got_pos[:, 2]) - position[:, 1]) > 0.5
    assert tall.any() and (got_pos[tall, 1] == position[tall, 1]).all(), "a wall-high cell never lifts an agent"


def test_neighbour_pairs_match_brute_force():
    for n in (0, 1, 2, 300):
        x, z = RNG.uniform(0, 10, n), RNG.uniform(0, 10, n)
        radius = RNG.uniform(0.2, 0.3, n)
        got = neighbour_pairs(x, z, radius, 0.6)
        want = neighbour_pairs_reference(x, z, radius)
        assert got[0] == want[0]
        if n >= 2 and want[1] < 0.6 / 0.6:
            assert got[1] == pytest.approx(want[1])
    same = np.zeros(5)
    assert neighbour_pairs(same, same, np.full(5, 0.3), 0.6) == (10, 0.0)


# -- the rules in small scenes -------------------------------------------------------------
def corridor_world(heights, settings=None, cell=0.5, seed=0):
    """A world over a hand-made heightmap (walls: the cells higher than max_step), one goal far along +z."""
    nz, nx = heights.shape
    hm = Heightmap(heights, 0.0, 0.0, cell)
    settings = settings or NavigationSettings()
    walk = walkable_mask(hm, settings.max_step)
    i, j = np.argwhere(walk)[-1]  # the walkable cell farthest along +z
    goal = np.array([[(j + 0.5) * cell, (i + 0.5) * cell]])
    world = World(seed=seed)
    plugin = NavigationPlugin(city=City([], [], [0, 0, nx * cell, nz * cell]), heightmap=hm, goal_points=goal,
                              settings=settings)
    world.add_plugin(plugin)
    return world, plugin


def test_agent_turns_away_from_a_wall_and_look_ahead_turns_sooner():
    heights = np.zeros((40, 40), np.float32)
    heights[20, :30] = 5.0  # a wall at z = 10..10.5 from x = 0 to 15; the way round is at x > 15
    first_turn = {}
    for look in (1, 4):
        world, _ = corridor_world(heights, NavigationSettings(look_ahead=look, probe=0.5, turn_rate=1e-6))
        world.spawn(1, position=[[10.0, 0.0, 7.0]], bearing=0.0, speed=1.3, goal=0)
        for k in range(200):
            world.step(0.1)
            pos = world.agents["position"][0]
            assert pos[2] < 10.0 - 0.3 + 0.02 or pos[0] > 15.0, "never through the wall, only round its end"
            step = world.agents["step"][0]
            if "z" not in first_turn.get(look, {}) and abs(step[0]) > 0.1 * math.hypot(step[0], step[2]):
                first_turn[look] = {"z": float(pos[2])}
        world.close()
    assert first_turn[4]["z"] < first_turn[1]["z"], first_turn


def test_agents_climb_small_steps_and_not_walls():
    heights = np.zeros((40, 20), np.float32)
    heights[10:, :] = 0.3  # a step up at z = 5
    heights[20:, :] = 1.5  # a wall at z = 10
    world, _ = corridor_world(heights, NavigationSettings(turn_rate=1e-6))
    world.spawn(3, position=[[3.0, 0, 2.0], [5.0, 0, 2.0], [7.0, 0, 2.0]], bearing=0.0, speed=1.5, goal=0)
    climbed = np.zeros(3, bool)
    for _ in range(100):
        world.step(0.1)
        pos = world.agents["position"]
        assert (pos[:, 2] < 10.0).all(), "the 1.5 m wall is never climbed"
        on_step = (pos[:, 2] >= 5.0) & (pos[:, 2] < 10.0)
        np.testing.assert_allclose(pos[on_step, 1], 0.3)
        np.testing.assert_allclose(pos[pos[:, 2] < 5.0, 1], 0.0)
        climbed |= on_step
    assert climbed.all(), "every agent climbed the 0.3 m step"
    world.close()


def test_boxed_in_agent_stays_put_without_nan():
    heights = np.full((9, 9), 6.0, np.float32)
    heights[4, 4] = 0.0  # a one-cell pit
    heights[0, :] = 0.0  # somewhere for the goal
    world, _ = corridor_world(heights)
    world.spawn(1, position=[[2.25, 0.0, 2.25]], bearing=1.0, heading=1.0, speed=1.3, goal=0)
    for dt in (0.1, 0.0, 5.0, 1e6):
        world.step(dt)
        assert all(np.isfinite(world.agents[c]).all() for c in ("position", "bearing", "heading"))
        np.testing.assert_array_equal(world.agents["position"][0], [2.25, 0.0, 2.25])
        assert world.agents["moved"][0] == 0.0
    world.close()


def test_map_edges_hold_agents_in():
    heights = np.zeros((16, 16), np.float32)
    world, _ = corridor_world(heights, NavigationSettings(turn_rate=1e-6))
    n = 40
    angles = np.linspace(0, 2 * np.pi, n, endpoint=False)
    world.spawn(n, position=np.c_[4 + 3.5 * np.sin(angles), np.zeros(n), 4 + 3.5 * np.cos(angles)],
                bearing=angles, speed=1.5, goal=0)
    for _ in range(100):
        world.step(0.2)
        p = world.agents["position"]
        assert ((p[:, [0, 2]] >= 0) & (p[:, [0, 2]] < 8)).all()
    world.close()


@pytest.fixture(scope="module")
def small_city():
    from engine.city.procedural import make_city

    return make_city(seed=1, size=120.0)


def nav_world(city, n, seed=0, **kwargs):
    world = World(seed=seed, capacity=max(n, 1))
    plugin = NavigationPlugin(city=city, **kwargs)
    world.add_plugin(plugin)
    plugin.spawn(world, n)
    return world, plugin


def test_everyone_in_one_cell_spreads_out(small_city):
    world, plugin = nav_world(small_city, 0)
    walk_cells = np.argwhere(world.resource(Walkable).mask)
    hm = world.resource(Heightmap)
    i, j = walk_cells[len(walk_cells) // 2]
    centre = [hm.x0 + (j + 0.5) * hm.cell, 0.0, hm.z0 + (i + 0.5) * hm.cell]
    plugin.place(world, np.tile(centre, (60, 1)))
    metrics = CrowdMetrics(world)
    assert metrics()["overlapping_pairs"] == 60 * 59 // 2
    for _ in range(300):
        world.step(0.1)
    m = metrics()
    assert world.agents.count == 60 and np.isfinite(world.agents["position"]).all()
    assert m["inside_buildings"] == 0 and m["overlapping_pairs"] == 0, "30 s later nobody overlaps"
    spread = np.ptp(world.agents["position"][:, [0, 2]], axis=0)
    assert spread.max() > 3.0
    world.close()


def test_spawning_inside_a_building_moves_to_the_nearest_walkable_cell(small_city):
    world, plugin = nav_world(small_city, 0)
    hm, walk = world.resource(Heightmap), world.resource(Walkable).mask
    i, j = np.argwhere(~walk & (hm.heights > 5))[0]
    inside = [hm.x0 + (j + 0.5) * hm.cell, 0.0, hm.z0 + (i + 0.5) * hm.cell]
    ids = plugin.place(world, [inside, [9e9, 0, 0]])
    p = world.agents["position"][world.agents.rows_of(ids)]
    ci, cj = hm.cell_of(p[:, 0], p[:, 2])
    assert walk[ci, cj].all()
    assert np.hypot(p[0, 0] - inside[0], p[0, 2] - inside[2]) < 40
    with pytest.raises(InvalidValueError, match="not finite"):
        plugin.place(world, [[np.nan, 0, 0]])
    with pytest.raises(InvalidValueError, match="non-finite"):
        world.spawn(1, position=[[0, np.nan, 0]])
    world.close()


def test_zero_and_huge_dt(small_city):
    world, _ = nav_world(small_city, 200)
    ids = world.agents.ids.copy()
    before = world.agents["position"].copy()

    def positions():  # by id: the spatial sort may reorder rows
        return world.agents["position"][world.agents.rows_of(ids)]

    world.step(0.0)
    np.testing.assert_array_equal(positions(), before)
    world.step(1e9)
    moved = np.hypot(*(positions() - before)[:, [0, 2]].T)
    settings = world.resource(NavigationSettings)
    assert np.isfinite(world.agents["position"]).all()
    assert moved.max() <= world.agents["speed"].max() * settings.max_dt * 1.01, "a huge dt is clamped"
    world.close()


def test_all_navigation_systems_write_only_what_they_declare(small_city):
    world, _ = nav_world(small_city, 300)
    step_guarded(world, 0.1, steps=3)
    assert [s.label() for s in world.active_systems] == ["SpatialSort", "Congestion", "Goals", "HeightmapAvoidance",
                                                         "InterCollision", "Locomotion", "Facing"]
    grid = world.system(InterCollision)
    for dt in (0.1, 0.0):  # with no time to walk the steering is skipped: its part is the gap between two clocks
        world.step(dt)
        assert list(grid.parts) == ["register", "steer", "resolve"]
        assert all(ms >= 0.0 for ms in grid.parts.values())
        assert sum(grid.parts.values()) <= world.timings["InterCollision"], "the parts are inside the system's time"
    assert dict(world.system(Locomotion).parts) == {}, "a system that does not time its parts has none"


def test_spatial_sort_orders_rows_by_tile_and_values_follow_ids(small_city):
    world, _ = nav_world(small_city, 500)
    ids = world.agents.ids.copy()
    speeds = world.agents["speed"].copy()  # a column no system writes
    by_id = dict(zip(ids.tolist(), speeds.tolist()))
    assert isinstance(world.system(SpatialSort), SpatialSort)
    world.step(0.0)  # frame 0: the sort runs
    p, hm = world.agents["position"].astype(np.float64), world.resource(Heightmap)
    key = np.floor((p[:, 2] - hm.z0) / 8.0).astype(np.int64) * 10**6 + np.floor((p[:, 0] - hm.x0) / 8.0)
    assert (np.diff(key) >= 0).all()
    assert {i: v for i, v in zip(world.agents.ids.tolist(), world.agents["speed"].tolist())} == by_id
    world.close()
    world.close()


def test_far_from_the_origin_gives_the_same_trajectories(tmp_path, small_city):
    rings = np.concatenate(small_city.footprints)
    offsets = np.cumsum([0] + [len(f) for f in small_city.footprints])
    runs = []
    for shift in (0.0, 100_000.0):
        path = tmp_path / f"city{int(shift)}.npz"
        np.savez(path, rings=rings + shift, offsets=offsets, heights=small_city.heights, axes="xz")  # scene x, z
        city = load_city(path, margin=8.0)
        world, _ = nav_world(city, 500, seed=3)
        for _ in range(200):
            world.step(1 / 30)
        runs.append((world.agents["position"].copy(), city.origin.copy()))
        world.close()
    (local_a, origin_a), (local_b, origin_b) = runs
    np.testing.assert_allclose(origin_b - origin_a, [100_000.0, 0.0, 100_000.0])
    np.testing.assert_allclose(local_a, local_b, atol=1e-3)


def test_long_run_10k_agents_stays_valid_and_deterministic():
    from engine.city.procedural import make_city

    city = make_city(seed=0)
    hashes = []
    for _ in range(2):
        world, _ = nav_world(city, 10_000, seed=11)
        hm, walk = world.resource(Heightmap), world.resource(Walkable).mask
        for _ in range(1200):  # 40 s (the long runs in the city: tests/test_crowd_flow.py)
            world.step(1 / 30)
            p = world.agents["position"]
            i, j = hm.cell_of(p[:, 0], p[:, 2])
            assert ((i >= 0) & (i < hm.shape[0]) & (j >= 0) & (j < hm.shape[1])).all(), "outside the map"
            assert walk[i, j].all(), "inside a building"
        assert world.agents.count == 10_000
        assert all(np.isfinite(world.agents[c]).all() for c in ("position", "bearing", "heading"))
        m = CrowdMetrics(world)()
        assert m["inside_buildings"] == 0 and m["outside_map"] == 0
        hashes.append(world.state_hash())
        world.close()
    assert hashes[0] == hashes[1]


def test_arriving_agents_get_another_goal_and_walk_cycles_follow_distance(small_city):
    world, _ = nav_world(small_city, 0)
    field = world.resource(FlowField)
    gx, gz = field.goals_xz[0]
    world.spawn(1, position=[[gx, 0.0, gz]], bearing=0.0, speed=1.2, goal=0, anim_phase=0.0)
    world.step(0.1)
    assert world.agents["goal"][0] != 0, "an agent at its goal is given another"
    walked, start = 0.0, float(world.agents["anim_phase"][0])
    for _ in range(20):
        world.step(0.1)
        walked += float(world.agents["moved"][0])
    phase = float(world.agents["anim_phase"][0])
    assert walked > 1.0
    assert phase == pytest.approx((start + walked / 1.3) % 1.0, abs=1e-4), "a cycle per 1.3 m: no sliding feet"
    world.close()


def test_settings_validation():
    with pytest.raises(InvalidValueError, match="max_step"):
        NavigationSettings(max_step=-1)
    with pytest.raises(InvalidValueError, match="look_ahead"):
        NavigationSettings(look_ahead=0)
