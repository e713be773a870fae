"""Faults: bad indices, non-finite state, damaged snapshots, failing setups and plugins; defined behaviour each.

Every case ends in an engine error that names what is wrong, or in a
defined recovery, and never in a crash or a half-changed world.
"""

from __future__ import annotations

import json
import os
import stat

import numpy as np
import pytest

from engine import (EngineError, InvalidValueError, NonFiniteError, PluginError, SnapshotError, System, World,
                    load_plugin)
from engine.atomic import atomic_write, remove_stale_temporaries
from engine.city.procedural import make_city
from systems.navigation import NavigationPlugin


@pytest.fixture(scope="module")
def city():
    return make_city(seed=3, size=120.0)


def walking_world(city, n=200, seed=0):
    world = World(seed=seed, capacity=n)
    plugin = NavigationPlugin(city=city)
    world.add_plugin(plugin)
    plugin.spawn(world, n)
    world.finalize()
    return world


# -- indices ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("goal", [10**6, -3, 8])
def test_out_of_range_goals_are_refused_at_spawn(city, goal):
    world = walking_world(city, 10)
    before = world.state_hash()
    with pytest.raises(InvalidValueError, match=r"column 'goal' must stay within \[0, 7\]"):
        world.spawn(1, goal=goal)
    with pytest.raises(InvalidValueError, match="goal"):
        world.agents["goal"] = goal
    assert world.state_hash() == before and world.agents.count == 10
    world.close()


def test_a_goal_written_behind_the_checks_is_caught_before_the_kernel_and_the_step_undone(city):
    world = walking_world(city, 50)
    world.step(1 / 30)
    world.agents["goal"][7] = 10**6  # straight into the array: no check can see this write
    before = world.state_hash()
    bad_id = int(world.agents.ids[7])
    with pytest.raises(InvalidValueError, match=rf"agents \[{bad_id}\] have goals \[1000000\]") as info:
        world.step(1 / 30)
    assert "undone" in " ".join(getattr(info.value, "__notes__", []))
    assert world.state_hash() == before and world.frame == 1
    world.close()


def test_a_snapshot_with_a_bad_goal_is_refused_and_nothing_changes(city, tmp_path):
    world = walking_world(city, 20)
    world.save(tmp_path / "ok.npz")
    arrays = dict(np.load(tmp_path / "ok.npz"))
    arrays["col_goal"] = arrays["col_goal"].copy()
    arrays["col_goal"][3] = 10**6
    np.savez(tmp_path / "bad.npz", **arrays)
    world.step(1 / 30)
    before = world.state_hash()
    with pytest.raises(SnapshotError, match="goal"):
        world.load(tmp_path / "bad.npz")
    assert world.state_hash() == before
    world.close()


# -- non-finite and huge positions ----------------------------------------------------------------------------
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_positions_injected_mid_run_are_named_and_the_step_undone(city, value):
    world = walking_world(city, 100)
    for _ in range(3):
        world.step(1 / 30)
    world.agents["position"][42, 0] = value
    before, bad_id = world.state_hash(), int(world.agents.ids[42])
    with pytest.raises(NonFiniteError, match=rf"agents \[{bad_id}\] have non-finite positions"):
        world.step(1 / 30)
    assert world.state_hash() == before and world.frame == 3
    world.agents["position"][42] = world.agents["position"][41]  # repaired: the run goes on
    world.step(1 / 30)
    world.close()


@pytest.mark.parametrize("x", [1e19, -1e19, 3e38])
def test_huge_coordinates_never_index_outside_the_maps(city, x):
    world = walking_world(city, 30)
    world.agents["position"][5, 0] = x
    world.agents["position"][6, 2] = x
    far = world.agents.ids[[5, 6]].copy()
    start = world.agents["position"][[5, 6]].copy()
    for _ in range(3):
        world.step(1 / 30)  # outside the map: a wall on every side, the agent stays put
    assert np.isfinite(world.agents["position"]).all()
    assert np.array_equal(world.agents["position"][world.agents.rows_of(far)], start)
    world.close()


def test_rollback_off_leaves_the_failed_step_and_says_nothing_was_undone(city):
    world = walking_world(city, 20)
    world.rollback = False
    world.agents["position"][0, 2] = np.nan
    with pytest.raises(NonFiniteError) as info:
        world.step(1 / 30)
    assert not getattr(info.value, "__notes__", [])
    world.close()


# -- snapshots ---------------------------------------------------------------------------------------------------
def tampered(tmp_path, world, change):
    world.save(tmp_path / "ok.npz")
    arrays = dict(np.load(tmp_path / "ok.npz"))
    change(arrays)
    np.savez(tmp_path / "bad.npz", **arrays)
    return tmp_path / "bad.npz"


def clock(arrays, **fields):
    data = json.loads(bytes(arrays["_world"]).decode())
    data.update(fields)
    arrays["_world"] = np.frombuffer(json.dumps(data).encode(), np.uint8)


def meta(arrays, **fields):
    data = json.loads(bytes(arrays["_meta"]).decode())
    data.update(fields)
    arrays["_meta"] = np.frombuffer(json.dumps(data).encode(), np.uint8)


@pytest.mark.parametrize("change, message", [
    (lambda a: clock(a, time="x"), "world clock"),
    (lambda a: clock(a, frame=-4), "frame -4"),
    (lambda a: clock(a, time=float("inf")), "time inf"),
    (lambda a: a.__setitem__("_ids", a["_ids"].reshape(-1, 1)), "one-dimensional"),
    (lambda a: meta(a, next_id=10**12), "next id"),
    (lambda a: a["col_position"].__setitem__((0, 0), np.nan), "non-finite"),
    (lambda a: a["col_radius"].__setitem__(2, -1.0), "radius"),
])
def test_a_damaged_snapshot_is_refused_before_anything_is_replaced(city, tmp_path, change, message):
    world = walking_world(city, 12)
    path = tampered(tmp_path, world, change)
    world.step(1 / 30)
    before, frame, when = world.state_hash(), world.frame, world.time
    with pytest.raises(SnapshotError, match=message):
        world.load(path)
    assert (world.state_hash(), world.frame, world.time) == (before, frame, when)
    world.step(1 / 30)
    world.close()


# -- systems and plugins --------------------------------------------------------------------------------------
def test_a_system_whose_setup_fails_once_leaves_the_world_finalisable(world):
    log = []

    class Flaky(System):
        attempts = 0

        def setup(self, world):
            Flaky.attempts += 1
            if Flaky.attempts == 1:
                raise RuntimeError("device busy")

        def run(self, dt):
            log.append("flaky")

    class After(System):
        after = (Flaky,)

        def setup(self, world):
            log.append("after setup")

        def run(self, dt):
            log.append("after")

    world.add_system(Flaky())
    world.add_system(After())
    with pytest.raises(RuntimeError, match="device busy"):
        world.step(0.1)
    assert world.frame == 0 and world.active_systems == []
    world.step(0.1)
    assert log == ["after setup", "flaky", "after"] and Flaky.attempts == 2


def test_a_plugin_that_fails_in_build_is_named_and_leaves_no_trace(world):
    from components import Column

    class Half:
        def build(self, w):
            w.declare(Column("half", np.float32, (), 0.0, "x"))
            w.insert(3.5)
            raise KeyError("config 'speed'")

    before_columns, before_resources = set(world.agents.schema), world.has(float)
    with pytest.raises(PluginError, match=r"plugin Half failed to build: KeyError"):
        world.add_plugin(Half())
    assert set(world.agents.schema) == before_columns and world.has(float) == before_resources
    world.step(0.1)


def test_plugins_that_fail_to_import_or_construct_are_engine_errors(tmp_path, monkeypatch):
    (tmp_path / "broken_plugin.py").write_text("raise RuntimeError('no licence server')\n")
    (tmp_path / "needy_plugin.py").write_text("class Needy:\n    def __init__(self):\n        raise TypeError('x')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(PluginError, match="failed while importing: RuntimeError: no licence server"):
        load_plugin("broken_plugin:Anything")
    with pytest.raises(PluginError, match="could not be made: TypeError"):
        load_plugin("needy_plugin:Needy")


# -- files -------------------------------------------------------------------------------------------------------
def test_atomic_write_gives_normal_permissions_and_keeps_existing_ones(tmp_path):
    umask = os.umask(0o022)
    try:
        with atomic_write(tmp_path / "a.bin") as handle:
            handle.write(b"x")
        assert stat.S_IMODE((tmp_path / "a.bin").stat().st_mode) == 0o644
        os.chmod(tmp_path / "a.bin", 0o600)
        with atomic_write(tmp_path / "a.bin") as handle:
            handle.write(b"y")
        assert stat.S_IMODE((tmp_path / "a.bin").stat().st_mode) == 0o600
    finally:
        os.umask(umask)


def test_stale_temporaries_of_killed_writers_are_removed(tmp_path):
    old, fresh = tmp_path / ".db.npz.abc.tmp", tmp_path / ".db.npz.def.tmp"
    old.write_bytes(b"half"), fresh.write_bytes(b"half")
    os.utime(old, (1, 1))
    assert remove_stale_temporaries(tmp_path) == 1
    assert not old.exists() and fresh.exists()


def test_headless_metrics_are_valid_json_with_no_agents(tmp_path, monkeypatch):
    from game.city_demo import main

    monkeypatch.setenv("THRONG_CACHE_DIR", str(tmp_path / "cache"))
    out = tmp_path / "demo"
    assert main(["--headless", "--frames", "1", "--agents", "0", "--width", "48", "--height", "32",
                 "--keyframes", "2", "--out", str(out)]) == 0
    text = (out / "metrics.json").read_text()
    assert "NaN" not in text
    metrics = json.loads(text)
    assert metrics["agents"] == 0 and metrics["error"] is None


def test_the_demo_reports_an_engine_error_in_one_line_and_keeps_what_it_wrote(tmp_path, monkeypatch, capsys):
    from game.city_demo import main

    monkeypatch.setenv("THRONG_CACHE_DIR", str(tmp_path / "cache"))
    out = tmp_path / "demo"
    code = main(["--headless", "--frames", "4", "--agents", "50", "--width", "48", "--height", "32",
                 "--keyframes", "2", "--out", str(out), "--plugin", "tests.outside.crowd_poison:PoisonPlugin"])
    assert code == 2
    err = [line for line in capsys.readouterr().err.splitlines() if "error" in line.lower()]
    assert len(err) == 1 and err[0].startswith("error: ") and "non-finite" in err[0], err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["frames_done"] == 2 and "NonFiniteError" in metrics["error"]
    assert sorted(p.name for p in out.glob("frame_*.png")) == ["frame_0000.png", "frame_0001.png"]
    assert main(["--headless", "--width", "20000", "--height", "32", "--agents", "5", "--frames", "1",
                 "--keyframes", "2", "--out", str(tmp_path / "wide")]) == 2
    assert "render target 20000 x 32 must be within" in capsys.readouterr().err


def test_engine_errors_share_one_base():
    assert issubclass(NonFiniteError, EngineError) and issubclass(PluginError, EngineError)


def test_a_crowd_that_would_not_fit_in_memory_is_refused_before_anything_is_built(monkeypatch):
    from game import scene

    monkeypatch.setattr(scene, "available_bytes", lambda: 8 * 10**9)
    with pytest.raises(InvalidValueError, match=r"5000000 agents need about 16.9 GB; 8.0 GB is available"):
        scene.build_scene(scene.SceneOptions(agents=5_000_000))
    assert scene.estimate_bytes(1_000_000) < 4e9
