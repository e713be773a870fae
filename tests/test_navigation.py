"""Navigation: kernels against references, the thesis' rules, hard cases, a long run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from engine import InvalidValueError, World
from engine.city.heightmap import Heightmap, walkable_mask
from engine.city.model import City, load_city
from engine.testing import step_guarded
from systems.goals import FlowField
from systems.goals import kernels as goal_kernels
from systems.goals import reference as goal_reference
from systems.heightmap_avoidance import kernels as avoid_kernels
from systems.heightmap_avoidance import reference as avoid_reference
from systems.inter_collision import CollisionGrid
from systems.inter_collision import kernels as grid_kernels
from systems.inter_collision import reference as grid_reference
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
def test_distance_field_matches_relaxation_reference():
    for seed in range(3):
        walkable = np.random.default_rng(seed).random((18, 23)) > 0.25
        walkable[5, 7] = True
        out = np.empty(walkable.shape, np.float32)
        goal_kernels.distance_field(walkable, 5, 7, 0.5, out)
        np.testing.assert_allclose(out, goal_reference.distance_field(walkable, 5, 7, 0.5), rtol=1e-6)
        assert out[5, 7] == 0 and np.isinf(out[~walkable]).all()


def test_steer_matches_reference():
    hm = random_heightmap()
    position, heading, _ = agents_on(hm, 500, seed=1)
    goals = RNG.uniform(-8, 8, size=(4, 2))
    field = RNG.uniform(0, 2 * np.pi, size=(4, *hm.shape)).astype(np.float32)
    field[:, ::3, ::5] = np.nan
    goal = RNG.integers(0, 4, 500).astype(np.int32)
    arrived = np.zeros(500, bool)
    got = heading.copy()
    goal_kernels.steer(position, got, goal, goals, field, hm.x0, hm.z0, 1 / hm.cell, 3.0, 0.3, arrived)
    want, want_arrived = goal_reference.steer(position, heading, goal, goals, field, hm.x0, hm.z0, 1 / hm.cell,
                                              3.0, 0.3)
    np.testing.assert_array_equal(arrived, want_arrived)
    np.testing.assert_allclose(got, want, atol=2e-6)


@pytest.mark.parametrize("look_ahead", [1, 3])
def test_avoid_heights_matches_reference(look_ahead):
    hm = random_heightmap(seed=look_ahead)
    position, heading, speed = agents_on(hm, 400, seed=look_ahead)
    step = np.zeros((400, 3), np.float32)
    got = heading.copy()
    args = (0.1, 0.5, math.radians(15), 25, 0.4, look_ahead)
    avoid_kernels.avoid_heights(position, got, speed, step, hm.heights, hm.x0, hm.z0, 1 / hm.cell, *args)
    want_heading, want_step = avoid_reference.avoid_heights(position, heading, speed, hm, *args)
    np.testing.assert_array_equal(got, want_heading)
    np.testing.assert_allclose(step, want_step, atol=1e-6)


def test_inter_collision_matches_reference():
    hm = random_heightmap(nz=60, nx=70, seed=5)  # several 8 m tiles, so colours and tiles interleave
    position, heading, speed = agents_on(hm, 900, seed=5)
    keep = np.isfinite(position[:, 1]) & (position[:, 1] < 1)
    position, heading = position[keep], heading[keep]
    n = len(position)
    step = np.zeros((n, 3), np.float32)
    step[:, 0], step[:, 2] = 0.3 * np.sin(heading), 0.3 * np.cos(heading)
    radius = RNG.uniform(0.2, 0.3, n).astype(np.float32)
    grid = CollisionGrid.covering(hm, 0.62)
    sidestep = np.radians([35.0, 70.0])
    for reverse in (False, True):
        got_step, got_heading = step.copy(), heading.copy()
        held = np.full(n, -1, np.int64)
        grid.cells[...] = -1
        inv = 1 / grid.cell
        order, done = np.empty(n, np.int64), np.empty(n, np.uint8)
        grid_kernels.register(position, grid.cells, held, grid.x0, grid.z0, inv, 1 / grid.tile, *grid.tiles, order,
                              grid.starts)
        cancelled = grid_kernels.resolve(position, got_step, got_heading, radius, grid.cells, held, order,
                                         grid.starts, done, grid.x0, grid.z0, inv, hm.heights, hm.x0, hm.z0,
                                         1 / hm.cell, 0.5, sidestep, reverse, True)
        sequence = grid_reference.processing_order(position, grid.x0, grid.z0, grid.tile, *grid.tiles, reverse)
        want_step, want_heading, want_cancelled = grid_reference.resolve(
            position, step, heading, radius, grid.cells.shape, grid.x0, grid.z0, grid.cell, hm, 0.5, sidestep,
            sequence, True)
        np.testing.assert_array_equal(got_step, want_step)
        np.testing.assert_array_equal(got_heading, want_heading)
        assert cancelled == want_cancelled and 0 < cancelled < n
        assert done.all()
        occupied = np.flatnonzero(grid.cells.ravel() >= 0)
        assert sorted(held[held >= 0].tolist()) == occupied.tolist(), "held lists exactly the written cells"
        grid_kernels.register(position[:0], grid.cells, held, grid.x0, grid.z0, inv, 1 / grid.tile, *grid.tiles,
                              order[:0], grid.starts)
        assert (grid.cells == -1).all(), "registering clears every held cell"


@pytest.mark.parametrize("per_template", [False, True])
def test_walk_matches_reference_and_refuses_a_rounded_step_into_a_wall(per_template):
    hm = random_heightmap(seed=7)
    position, _, _ = agents_on(hm, 300, seed=7)
    position[:, 1] = np.nan_to_num(position[:, 1], posinf=0)
    step = RNG.normal(scale=0.3, size=(300, 3)).astype(np.float32)
    step[:, 1] = 0
    phase = RNG.uniform(0, 1, 300).astype(np.float32)
    inv = np.array([1 / 1.3, 1 / 1.6, 0.0]) if per_template else np.array([1 / 1.3])
    template = RNG.integers(-1, 4, 300).astype(np.int32) if per_template else np.zeros(0, np.int32)  # -1, 3: first
    got_pos, got_step, moved, got_phase = position.copy(), step.copy(), np.zeros(300, np.float32), phase.copy()
    walk_kernels.walk(got_pos, got_step, moved, got_phase, hm.heights, hm.x0, hm.z0, 1 / hm.cell, inv, template, 0.5)
    want_pos, want_moved, want_phase, want_step = walk_reference.walk(position, step, phase, hm, inv, 0.5,
                                                                      template if per_template else None)
    np.testing.assert_array_equal(got_step, want_step)
    np.testing.assert_allclose(got_pos, want_pos, atol=1e-6)
    np.testing.assert_allclose(moved, want_moved, rtol=1e-6)
    np.testing.assert_allclose(got_phase, want_phase, atol=1e-6)
    assert ((got_phase >= 0) & (got_phase < 1)).all()
    if per_template:
        assert (got_phase[template == 2] == phase[template == 2]).all(), "a template without a walk cycle stands still"
    assert (got_step[:, 0] == 0).any(), "some random steps hit walls and were refused"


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
    """A world over a hand-made heightmap (walls where height > max_step), one goal far along +z."""
    nz, nx = heights.shape
    city = City([], [], [0, 0, nx * cell, nz * cell])
    hm = Heightmap(heights, 0.0, 0.0, cell)
    world = World(seed=seed)
    plugin = NavigationPlugin(city=city, goals=1)
    plugin.build = lambda w: _build_on(plugin, w, hm, settings or NavigationSettings())
    world.add_plugin(plugin)
    return world, plugin


def _build_on(plugin, world, hm, settings):
    from components.motion import RADIUS, SPEED
    from components.navigation import ANIM_PHASE, GOAL, MOVED, STEP
    from systems.goals import Goals, build_flow_field
    from systems.heightmap_avoidance import HeightmapAvoidance
    from systems.inter_collision import InterCollision
    from systems.locomotion import Gait, Locomotion

    world.declare(SPEED, RADIUS, GOAL, STEP, MOVED, ANIM_PHASE)
    walk = walkable_mask(hm, settings.max_step)
    i, j = np.argwhere(walk)[-1]  # the walkable cell farthest along +z
    goal = np.array([[hm.x0 + (j + 0.5) * hm.cell, hm.z0 + (i + 0.5) * hm.cell]])
    for resource in (plugin.city, hm, Walkable(walk), settings, build_flow_field(hm, walk, goal),
                     CollisionGrid.covering(hm, 0.62), Gait(1.3)):
        world.insert(resource)
    for system in (Goals(), HeightmapAvoidance(), InterCollision(), Locomotion()):
        world.add_system(system)


def test_agent_turns_away_from_a_wall_and_look_ahead_turns_sooner():
    heights = np.zeros((40, 40), np.float32)
    heights[20, :30] = 5.0  # a wall at z = 10..10.5 from x = 0 to 15; the way round is at x > 15
    first_turn = {}
    for look in (1, 4):
        world, _ = corridor_world(heights, NavigationSettings(look_ahead=look, probe=0.5, turn_rate=1e-6))
        world.spawn(1, position=[[10.0, 0.0, 7.0]], heading=0.0, speed=1.3, goal=0)
        for k in range(200):
            world.step(0.1)
            pos = world.agents["position"][0]
            assert pos[2] < 10.0, "never through the wall"
            if "z" not in first_turn.get(look, {}) and abs(math.sin(world.agents["heading"][0])) > 0.1:
                first_turn[look] = {"z": float(pos[2])}
        world.close()
    assert first_turn[4]["z"] < first_turn[1]["z"], first_turn


def test_agents_climb_small_steps_and_not_walls():
    heights = np.zeros((40, 20), np.float32)
    heights[10:, :] = 0.3  # a step up at z = 5
    heights[20:, :] = 1.5  # a wall at z = 10
    world, _ = corridor_world(heights, NavigationSettings(turn_rate=1e-6))
    world.spawn(3, position=[[3.0, 0, 2.0], [5.0, 0, 2.0], [7.0, 0, 2.0]], heading=0.0, speed=1.5, goal=0)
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
    world.spawn(1, position=[[2.25, 0.0, 2.25]], heading=1.0, speed=1.3, goal=0)
    for dt in (0.1, 0.0, 5.0, 1e6):
        world.step(dt)
        assert np.isfinite(world.agents["position"]).all() and np.isfinite(world.agents["heading"]).all()
        np.testing.assert_array_equal(world.agents["position"][0], [2.25, 0.0, 2.25])
        assert world.agents["moved"][0] == 0.0
    world.close()


def test_map_edges_hold_agents_in():
    heights = np.zeros((16, 16), np.float32)
    world, _ = corridor_world(heights, NavigationSettings(turn_rate=1e-6))
    n = 40
    angles = np.linspace(0, 2 * np.pi, n, endpoint=False)
    world.spawn(n, position=np.c_[4 + 3.5 * np.sin(angles), np.zeros(n), 4 + 3.5 * np.cos(angles)],
                heading=angles, speed=1.5, goal=0)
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
    assert [s.label() for s in world.active_systems] == ["SpatialSort", "Goals", "HeightmapAvoidance",
                                                         "InterCollision", "Locomotion"]


def test_spatial_sort_orders_rows_by_tile_and_values_follow_ids(small_city):
    world, _ = nav_world(small_city, 500)
    ids = world.agents.ids.copy()
    goals = world.agents["goal"].copy()
    by_id = dict(zip(ids.tolist(), goals.tolist()))
    assert isinstance(world.system(SpatialSort), SpatialSort)
    world.step(0.0)  # frame 0: the sort runs
    p, hm = world.agents["position"].astype(np.float64), world.resource(Heightmap)
    key = np.floor((p[:, 2] - hm.z0) / 8.0).astype(np.int64) * 10**6 + np.floor((p[:, 0] - hm.x0) / 8.0)
    assert (np.diff(key) >= 0).all()
    assert {i: g for i, g in zip(world.agents.ids.tolist(), world.agents["goal"].tolist())} == by_id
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
        for _ in range(2000):
            world.step(1 / 30)
            p = world.agents["position"]
            i, j = hm.cell_of(p[:, 0], p[:, 2])
            assert ((i >= 0) & (i < hm.shape[0]) & (j >= 0) & (j < hm.shape[1])).all(), "outside the map"
            assert walk[i, j].all(), "inside a building"
        assert world.agents.count == 10_000
        assert np.isfinite(world.agents["position"]).all() and np.isfinite(world.agents["heading"]).all()
        m = CrowdMetrics(world)()
        assert m["inside_buildings"] == 0 and m["outside_map"] == 0
        hashes.append(world.state_hash())
        world.close()
    assert hashes[0] == hashes[1]


def test_arriving_agents_get_another_goal_and_walk_cycles_follow_distance(small_city):
    world, _ = nav_world(small_city, 0)
    field = world.resource(FlowField)
    gx, gz = field.goals_xz[0]
    world.spawn(1, position=[[gx, 0.0, gz]], heading=0.0, speed=1.2, goal=0, anim_phase=0.0)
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
