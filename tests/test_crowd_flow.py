"""Crowd flow: exact walls, no tunnelling, any radius, crowds that spread, long runs that keep moving.

Every check measures against an independent truth: the exact footprint
polygons (shapely), the stored float32 positions with the agents' own radii.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from engine import World
from engine.city.heightmap import Heightmap
from engine.city.model import City, load_city
from engine.city.procedural import make_city
from systems.inter_collision import CollisionGrid
from systems.navigation import NavigationPlugin
from systems.navigation_metrics import CrowdMetrics, Footprints
from systems.navigation_settings import NavigationSettings


def box(x0, z0, x1, z1):
    return np.array([(x0, z0), (x1, z0), (x1, z1), (x0, z1)], float)


def walled_world(footprints, bounds, goal, settings=None, cell=0.25, capacity=100, **plugin_options):
    city = City(footprints, np.full(len(footprints), 3.0), bounds)
    world = World(seed=0, capacity=capacity)
    plugin = NavigationPlugin(city=city, cell=cell, goal_points=np.array([goal], float),
                              settings=settings or NavigationSettings(), **plugin_options)
    world.add_plugin(plugin)
    return world, plugin


def assert_valid(world, metrics=None):
    """No centre in a footprint, no disc more than 2 cm past a wall, no overlapping pair, all finite."""
    m = (metrics or CrowdMetrics(world))()
    assert np.isfinite(world.agents["position"]).all()
    assert m["inside_buildings"] == 0, m
    assert m["wall_crossings"] == 0, m
    assert m["overlapping_pairs"] == 0, m
    assert m["outside_map"] == 0, m
    return m


def test_a_thin_wall_holds_the_fastest_agents_at_the_largest_dt():
    # a 10 cm wall across the map but for a gap at its far end; the goal is behind it
    wall = box(-20.0, -0.05, 16.0, 0.05)
    world, plugin = walled_world([wall], [-20, -10, 20, 10], (-15.0, 8.0))
    speed = 15.0  # the fastest the speed column accepts
    settings = world.resource(NavigationSettings)
    ids = plugin.place(world, np.c_[np.linspace(-18, 14, 30), np.zeros(30), np.full(30, -2.0)], radius=0.3)
    world.agents["speed"] = speed
    footprints = Footprints(world.resource(City), world.resource(Heightmap), settings.max_step)
    metrics = CrowdMetrics(world)
    def where():  # by id: the spatial sort reorders rows
        return world.agents["position"][world.agents.rows_of(ids)][:, [0, 2]].astype(np.float64)

    for _ in range(80):
        before = where()
        world.step(10.0)  # clamped to max_dt: steps of speed * max_dt = 3.75 m, longer than anything in the scene
        after = where()
        assert np.hypot(*(after - before).T).max() <= speed * settings.max_dt * (1 + 1e-6)
        sides = np.sign(before[:, 1]) != np.sign(after[:, 1])
        with np.errstate(invalid="ignore", divide="ignore"):
            at = before[:, 0] + (after[:, 0] - before[:, 0]) * before[:, 1] / (before[:, 1] - after[:, 1])
        assert not (sides & (at < 16.0)).any(), "a step jumped the wall (it may only pass its end, x > 16)"
        assert_valid(world, metrics)
    assert footprints.exact
    world.agents["speed"] = 1.3  # then at walking pace: round the wall's end, never through it
    for _ in range(40 * 30):
        world.step(1 / 30)
    assert_valid(world, metrics)
    assert (world.agents["position"][world.agents.rows_of(ids), 2] > 0).sum() >= 10, "round the end"
    world.close()


@pytest.mark.parametrize("grid_cell, radius", [(None, 2.5), (1.0, 1.5)])
def test_agents_larger_than_a_grid_cell_never_overlap(grid_cell, radius):
    """Twelve bodies wider than the collision grid's cells (5 m across on the default 2 m cells, 3 m on 1 m ones)
    walking at each other: never an overlap, a wall crossing or a centre in the building."""
    options = {} if grid_cell is None else {"grid_cell": grid_cell}
    world, plugin = walled_world([box(30, 30, 31, 31)], [-20, -20, 40, 40], (15.0, 15.0), cell=0.5, **options)
    assert radius > world.resource(CollisionGrid).cell
    angles = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    start = np.c_[15 + 12 * np.sin(angles), np.zeros(12), 15 + 12 * np.cos(angles)]
    plugin.place(world, start, radius=radius)
    world.agents["bearing"] = np.mod(angles + np.pi, 2 * np.pi).astype(np.float32)  # all towards the centre
    metrics = CrowdMetrics(world)
    for _ in range(300):
        world.step(1 / 30)
        assert_valid(world, metrics)
    world.close()


def test_a_walker_behind_a_slower_one_overtakes_it():
    """On open ground, a walker at 1.5 m/s behind one at 0.9 m/s bound for the same goal gets past it within
    10 s instead of following at its pace (the time gap's slowing counts when the ways are compared), and
    both stay valid."""
    city = City([box(100.0, 100.0, 101.0, 101.0)], np.array([3.0]), np.array([-20.0, -20.0, 110.0, 110.0]))
    world = World(seed=0, capacity=10)
    plugin = NavigationPlugin(city=city, cell=0.5, goal_points=np.array([(60.0, 0.0)]))
    world.add_plugin(plugin)
    ids = plugin.place(world, np.array([(-10.0, 0.0), (-12.0, 0.0)]), speed=(1.2, 0.0), radius=0.3)
    rows = world.agents.rows_of(ids)
    world.agents["speed"][rows] = [0.9, 1.5]
    metrics = CrowdMetrics(world)
    for _ in range(10 * 30):
        world.step(1 / 30)
    x = world.agents["position"][world.agents.rows_of(ids), 0]
    assert x[1] > x[0] + 0.6, f"the fast walker is still behind: {x}"
    assert_valid(world, metrics)
    world.close()


def test_a_thousand_agents_spawned_in_one_spot_spread_out():
    """Stated: overlapping pairs never rise and fall below 10% of the start within 25 s (not to 0: the last
    pairs part slowly, held in by the crowd around them, which must never overlap). How a heap parts is
    chaotic: the time it takes varies with the spot's rounding by several seconds, whatever the steering's
    resteer (15 s, stated before, held here at the origin but not at other spots), so the time has a margin."""
    world, plugin = walled_world([box(60, 60, 61, 61)], [-40, -40, 70, 70], (50.0, -30.0), capacity=1000)
    plugin.place(world, np.zeros((1000, 3)), radius=0.3)
    metrics = CrowdMetrics(world)
    first = metrics()
    assert first["overlapping_pairs"] == 1000 * 999 // 2
    overlapping = [first["overlapping_pairs"]]
    for _ in range(25):
        for _ in range(30):
            world.step(1 / 30)
        m = metrics()
        assert m["overlapping_pairs"] <= overlapping[-1], "overlapping pairs never increase"
        overlapping.append(m["overlapping_pairs"])
        assert m["inside_buildings"] == 0 and m["wall_crossings"] == 0
    assert overlapping[-1] < 0.1 * overlapping[0], overlapping
    spread = np.ptp(world.agents["position"][:, [0, 2]], axis=0)
    assert spread.min() > 10.0
    world.close()


def test_a_70_cm_opening_passes_agents_of_radius_20_cm():
    h = 0.35
    walls = [box(-0.1, -10.0, 0.1, -h), box(-0.1, h, 0.1, 10.0)]  # a wall at x = 0 with a 0.7 m door at z = 0
    world, plugin = walled_world(walls, [-10, -10, 10, 10], (7.0, 0.0), cell=0.1)
    rng = np.random.default_rng(0)
    start = np.c_[rng.uniform(-8, -2, 20), np.zeros(20), rng.uniform(-6, 6, 20)]
    plugin.place(world, start, radius=0.2)
    metrics = CrowdMetrics(world)
    for _ in range(60 * 30):
        world.step(1 / 30)
        if (world.agents["position"][:, 0] > 0.5).all():
            break
    assert (world.agents["position"][:, 0] > 0.5).all(), "everyone went through the door"
    assert_valid(world, metrics)
    world.close()


def irregular_geojson(path, seed=0, size=110.0):
    """A GeoJSON city of rotated boxes, triangles and L-shapes (map x/y in metres, heights in floors or metres)."""
    rng = np.random.default_rng(seed)
    features = []
    for gx in np.arange(-size / 2 + 12, size / 2 - 12, 18.0):
        for gy in np.arange(-size / 2 + 12, size / 2 - 12, 18.0):
            kind = rng.integers(0, 3)
            a = rng.uniform(0, np.pi)
            if kind == 0:
                w, d = rng.uniform(4, 9, 2)
                ring = np.array([(-w, -d), (w, -d), (w, d), (-w, d)])
            elif kind == 1:
                ring = np.array([(-6, -5), (7, -3), (-1, 6.5)])
            else:
                ring = np.array([(-6, -6), (6, -6), (6, -2), (-2, -2), (-2, 6), (-6, 6)])
            rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
            ring = ring @ rot.T + (gx + rng.uniform(-2, 2), gy + rng.uniform(-2, 2))
            props = {"height": f"{rng.uniform(4, 30):.1f} m"} if kind else {"building:levels": int(rng.integers(1, 9))}
            features.append({"type": "Feature", "properties": props,
                             "geometry": {"type": "Polygon", "coordinates": [ring.tolist() + [ring[0].tolist()]]}})
    path.write_text(json.dumps({"type": "FeatureCollection", "features": features}))
    return path


def long_run(city, n, steps, seed=0):
    """Metrics every 10 s of a crowd of ``n`` in ``city`` over ``steps`` steps at dt 1/30 (stuck over the last 2 s)."""
    world = World(seed=seed, capacity=n)
    plugin = NavigationPlugin(city=city)
    world.add_plugin(plugin)
    plugin.spawn(world, n)
    metrics, rows = CrowdMetrics(world), []
    for k in range(1, steps + 1):
        world.step(1 / 30)
        if k % 300 == 240:
            metrics.mark()
        if k % 300 == 0:
            rows.append(assert_valid(world, metrics))
    world.close()
    return rows


# the default city at the default density (240 m a side per 10,000 agents), CI-sized; the acceptance asks at most
# 2% stuck after the first 10 s (the runs are deterministic)
LONG_RUN_AGENTS = 3000
STUCK_ASKED = 0.02


def test_long_run_in_the_default_city_keeps_moving_and_stays_valid():
    n = LONG_RUN_AGENTS
    rows = long_run(make_city(seed=0, size=240.0 * math.sqrt(n / 10_000)), n, 3000)
    stuck = [r["stuck"] / n for r in rows]
    assert max(stuck[1:]) <= STUCK_ASKED, stuck  # every checkpoint after the first 10 s
    assert min(r["mean_progress"] for r in rows) > 0.4, rows


def test_long_run_in_an_irregular_geojson_city(tmp_path):
    city = load_city(irregular_geojson(tmp_path / "city.geojson"))
    assert len(city.footprints) > 20
    rows = long_run(city, 1500, 1500, seed=2)
    stuck = [r["stuck"] / 1500 for r in rows]
    assert max(stuck[1:]) <= STUCK_ASKED, stuck


@pytest.mark.parametrize("field, value", [("passing", 2.0), ("headway", 0.0), ("sight", -1.0), ("patience", -1.0),
                                          ("patience", math.nan), ("slow", math.inf), ("route", "home"),
                                          ("arrival_spread", -1.0), ("resteer", 0), ("resteer", 1.5),
                                          ("reroute_batch", 0), ("reroute_batch", 2.0), ("relaxation", -0.5),
                                          ("relaxation", math.nan), ("congestion", -1.0)])
def test_settings_refuse_bad_steering_values(field, value):
    from engine import InvalidValueError

    with pytest.raises(InvalidValueError, match=field):
        NavigationSettings(**{field: value})
    assert NavigationSettings(patience=math.inf).patience == math.inf, "inf: never give up"


def test_an_agent_out_of_patience_joins_the_stream_it_is_caught_in():
    from systems.goals import FlowField
    from systems.goals.system import MIN_DRIFT, with_the_flow

    goals = [(15.0, 0.0), (-15.0, 0.0), (0.0, 15.0), (0.0, -15.0)]  # east, west, north, south of an open square
    city = City([box(100.0, 100.0, 101.0, 101.0)], np.array([3.0]), np.array([-20.0, -20.0, 110.0, 110.0]))
    world = World(seed=0, capacity=10)
    world.add_plugin(NavigationPlugin(city=city, cell=0.5, goal_points=np.array(goals)))
    field = world.resource(FlowField)
    x, z = np.zeros(6), np.zeros(6)
    x[4], z[5] = np.nan, 1e19  # not a place: the fallback
    velocity = np.array([(0.3, 0.0), (0.3, 0.0), (0.0, -0.2), (0.9 * MIN_DRIFT, 0.0), (0.3, 0.0), (0.3, 0.0)],
                        np.float32)
    current = np.array([1, 0, 1, 1, 1, 1])
    fallback = np.array([3, 3, 0, 2, 2, 2])
    got = with_the_flow(field, x, z, velocity, current, fallback)
    # drifting east: the east goal; already bound east: the next best (north or south, not back west); drifting
    # south: the south goal; too slow to have a direction, or nowhere: the fallback
    assert got[0] == 0 and got[1] in (2, 3) and got[2] == 3
    assert got[3:].tolist() == [2, 2, 2]
    # against a plain loop on seeded random agents
    rng = np.random.default_rng(4)
    m = 200
    x, z = rng.uniform(-19, 19, m), rng.uniform(-19, 19, m)
    velocity = rng.normal(0, 0.4, (m, 2)).astype(np.float32)
    current, fallback = rng.integers(0, 4, m), rng.integers(0, 4, m)
    got = with_the_flow(field, x, z, velocity, current, fallback)
    for r in range(m):
        i, j = int((z[r] - field.z0) / field.cell), int((x[r] - field.x0) / field.cell)
        scores = [math.sin(h) * velocity[r, 0] + math.cos(h) * velocity[r, 1] if g != current[r] and
                  math.isfinite(h) else -math.inf for g, h in enumerate(field.heading_at(slice(None), i, j).astype(float))]
        drifting = math.hypot(*velocity[r].astype(float)) > MIN_DRIFT
        want = int(np.argmax(scores)) if drifting and max(scores) > -math.inf else fallback[r]
        assert got[r] == want, r


def test_settings_overrides_from_a_command_line_are_typed_and_checked():
    from engine import InvalidValueError

    assert NavigationSettings.overrides(["headway=0.3", "resteer=2", "route=cycle"]) == {
        "headway": 0.3, "resteer": 2, "route": "cycle"}
    for item, says in (("clamp_dt=1", "has no 'clamp_dt'"), ("headway", "headway takes float"),
                       ("resteer=2.5", "resteer takes int"), ("headway=-1", "headway must be a positive")):
        with pytest.raises(InvalidValueError, match=says):
            NavigationSettings.overrides([item])


CROWD_BITS = """
import hashlib, sys
import numpy as np
from engine import World
from engine.city.procedural import make_city
from systems.inter_collision import CollisionGrid
from systems.navigation import NavigationPlugin
world = World(seed=4, capacity=800, parallel_from=0)  # all threads, though a crowd this small would step on one
plugin = NavigationPlugin(city=make_city(seed=4, size=70.0))
world.add_plugin(plugin)
plugin.spawn(world, 800)
for _ in range(90):
    world.step(1 / 30)
a = world.agents
rows = np.argsort(a.ids)
digest = hashlib.sha1()
for column in (a.ids[rows], a["position"][rows], a["goal"][rows], a["velocity"][rows]):
    digest.update(np.ascontiguousarray(column).tobytes())
import numba
print(numba.get_num_threads(), digest.hexdigest())
"""


def test_a_crowd_steps_bit_for_bit_the_same_on_one_thread_as_on_two():
    """Nothing a step computes depends on the thread count (the rerouting batch is a setting, the tiles of a
    colour never interact): 3 s of a city crowd, rerouted on the way, end on the same bits with numba on one
    thread and on two (each its own process, so it runs on a one-core machine too)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    out = {}
    for threads in (1, 2):
        env = {**os.environ, "NUMBA_NUM_THREADS": str(threads), "PYTHONPATH": str(root)}
        done = subprocess.run([sys.executable, "-c", CROWD_BITS], capture_output=True, text=True, env=env, cwd=root,
                              timeout=600)
        assert done.returncode == 0, done.stderr
        used, digest = done.stdout.split()
        assert int(used) == threads
        out[threads] = digest
    assert out[1] == out[2]


def test_speeding_up_takes_the_relaxation_time_at_any_step():
    """The share of the way to the preferred speed one step may gain: dt / relaxation, at most 1 (a huge step, or
    relaxation 0: at once); 0 for dt 0 (nothing moves)."""
    s = NavigationSettings(relaxation=0.6)
    assert s.speed_up(0.03) == pytest.approx(0.05)
    assert s.speed_up(0.0) == 0.0 and s.speed_up(1e9) == 1.0
    assert NavigationSettings(relaxation=0.0).speed_up(1 / 30) == 1.0
