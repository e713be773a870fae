"""The benchmark interface: the protocol's statistics, the JSON document, and quick smoke runs of the scripts."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from benchmarks.protocol import Report, Timing, differs, interleaved, paired_ratio, ratio_text
from engine.errors import InvalidValueError
from systems.inter_collision import CollisionGrid


def test_interleaved_runs_variants_in_turn_and_needs_three_rounds():
    calls = []
    timings = interleaved({"a": lambda: calls.append("a") or 1.0, "b": lambda: calls.append("b") or 2.0}, rounds=4)
    assert calls == ["a", "b"] * 4
    assert timings["a"].median == 1.0 and timings["b"].samples == (2.0,) * 4
    with pytest.raises(ValueError, match="at least 3"):
        interleaved({"a": lambda: 1.0}, rounds=2)


def test_a_difference_inside_the_spread_is_reported_as_none():
    base, noisy = Timing((10.0, 12.0, 11.0)), Timing((10.5, 11.5, 11.2))
    assert not differs(noisy, base) and ratio_text(noisy, base).startswith("same")
    slow = Timing((20.0, 21.0, 20.5))
    assert differs(slow, base) and ratio_text(slow, base) == f"{20.5 / 11.0:.3f}"


def test_paired_ratios_cancel_a_drift_shared_by_both_variants():
    drift = (1.0, 2.0, 3.0, 1.5)
    base, new = Timing(tuple(10 * d for d in drift)), Timing(tuple(11 * d for d in drift))
    assert not differs(new, base)  # the drift hides the 10% in the spreads
    median, low, high = paired_ratio(new, base)
    assert median == pytest.approx(1.1) and low == pytest.approx(1.1) and high == pytest.approx(1.1)


def test_report_json_has_command_commit_machine_and_rows_without_nan(tmp_path):
    report = Report("benchmarks.example")
    report.add(frame_ms=1.5, psnr_db=math.nan, agents=3)
    report.write(tmp_path / "r.json")
    document = json.loads((tmp_path / "r.json").read_text())
    assert set(document) >= {"command", "commit", "machine", "rows"}
    assert document["rows"] == [{"frame_ms": 1.5, "psnr_db": None, "agents": 3}]
    assert "frame_ms" in report.table() and "psnr_db" in report.table()


def test_the_quick_report_runs_every_benchmark_and_writes_tables_and_plots(tmp_path, monkeypatch):
    """The CI smoke test of every benchmark script (reduced sizes) and of the report built from their JSON."""
    from benchmarks import report

    monkeypatch.setenv("THRONG_CACHE_DIR", str(tmp_path / "cache"))
    out = tmp_path / "report"
    assert report.main(["--quick", "--out", str(out)]) == 0
    text = (out / "REPORT.md").read_text()
    assert "speed against error" in text and "Commit" in text
    assert len(list(out.glob("*.png"))) >= 6
    columns = {"frame": {"frame_ms", "psnr_db", "ssim", "speedup", "psnr_1spp_db"},
               "navigation": {"ns_per_agent_step", "overlapping_pairs", "stuck_frac", "wall_crossings", "t_s",
                              "inside_buildings", "progress", "InterCollision.steer_ms"},
               "engine_overhead": {"engine_ms", "overhead_per_system_us"},
               "popping": {"mean_change", "max_jump"}, "step_undo": {"overhead_frac"},
               "texture_groups": {"working_set_mb", "rule", "psnr_db"},
               "impostor_bake": {"psnr_db", "tight_mb", "magnification"},
               "lighting": {"overhead_frac", "gather_ms", "build_ms", "mean_abs_error", "psnr_db",
                            "most_lights_in_a_tile"},
               "shadows": {"overhead_frac", "build_ms", "texel_m", "coverage_error", "misclassified_frac",
                           "shadow_line_cm", "ground_iou", "crowd_shadow_iou"},
               "culling": {"false_culls", "speedup", "culled_frac", "hidden_frac", "culling_ms", "frame_speedup"},
               "templates": {"frame_ratio_vs_one", "memory_frac_of_rgba8", "psnr_db", "ratio_vs_page",
                             "slide_mean_m_s", "straight_mean_m_s", "facing"}}
    for name, wanted in columns.items():
        document = json.loads((out / f"{name}.json").read_text())
        assert document["command"].startswith(f"python -m benchmarks.{name} --json")
        assert wanted <= set().union(*document["rows"]), name
    # one benchmark again: the report keeps the others' tables from their JSON, each section naming its commit
    before = {name: (out / f"{name}.json").read_text() for name in columns if name != "engine_overhead"}
    assert report.main(["--quick", "--out", str(out), "--only", "engine_overhead"]) == 0
    assert all((out / f"{name}.json").read_text() == text for name, text in before.items())
    again = (out / "REPORT.md").read_text()
    assert all(f"## {name}" in again for name in columns) and again.count(", commit `") == len(columns)
    # no benchmark at all: a section follows its JSON, run on its own since, and no JSON is written
    document = json.loads((out / "navigation.json").read_text())
    document["commit"] = "abc1234"
    (out / "navigation.json").write_text(json.dumps(document))
    written = {path.name: path.stat().st_mtime_ns for path in out.glob("*.json")}
    assert report.main(["--out", str(out), "--rebuild"]) == 0
    rebuilt = (out / "REPORT.md").read_text()
    assert "--rebuild" in rebuilt and "commit `abc1234`" in rebuilt and rebuilt.count(", commit `") == len(columns)
    assert {path.name: path.stat().st_mtime_ns for path in out.glob("*.json")} == written
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(SystemExit, match="missing"):
        report.main(["--quick", "--out", str(empty), "--only", "engine_overhead"])
    with pytest.raises(SystemExit, match="--rebuild: the JSON of an earlier run is missing"):
        report.main(["--out", str(empty), "--rebuild"])


def test_the_reroute_ab_compares_one_batch_of_two_commits(tmp_path):
    """Against HEAD with the two files as committed: the same factor, distances and headings; a row with both
    times; a commit that does not exist refused by name."""
    import subprocess

    from benchmarks import reroute_ab
    from benchmarks.revisions import ROOT

    committed = subprocess.run(["git", "diff", "--quiet", "HEAD", "--", *reroute_ab.FILES], cwd=ROOT)
    path = tmp_path / "reroute.json"
    assert reroute_ab.main(["--quick", "--json", str(path)]) == 0
    (row,) = json.loads(path.read_text())["rows"]
    assert row["agents"] == 2000 and row["goals"] == 2 and row["batch_ms_rev"] > 0 and row["batch_ms_tree"] > 0
    assert 0 < row["ratio_low"] <= row["ratio_tree_over_rev"] <= row["ratio_high"]
    if committed.returncode == 0:
        assert row["same_factor"] and row["same_distance"] and row["same_heading"]
    with pytest.raises(SystemExit, match="no systems/congestion.py at 'no-such-commit'"):
        reroute_ab.main(["--quick", "--against", "no-such-commit"])


def test_the_scenarios_benchmark_measures_our_crowd_with_pedpy(tmp_path, capsys):
    """The quick run of the standard scenarios (ours only: ORCA and JuPedSim are the bench extra's), with
    plausible physics: slower when denser, more flow through a wider door, the counterflow corridor not jammed
    (at least 95% through in 60 s, the census's bar; seed 0 leaves one walker 0.4 m short of its exit) in more
    order than a shuffled crowd. An unknown --plugin number is refused by name before anything runs."""
    from benchmarks import counterflow_seeds, scenarios

    with pytest.raises(SystemExit):
        scenarios.main(["--quick", "--plugin", "warp=1"])
    assert "NavigationPlugin has no 'warp'" in capsys.readouterr().err

    path = tmp_path / "scenarios.json"
    assert scenarios.main(["--quick", "--methods", "ours", "--json", str(path), "--plots", str(tmp_path)]) == 0
    rows = json.loads(path.read_text())["rows"]
    ring = sorted((r for r in rows if r["scenario"] == "ring"), key=lambda r: r["density"])
    assert len(ring) == 2 and ring[0]["speed_mps"] > ring[1]["speed_mps"] > 0
    assert all(abs(r["speed_mps"] - r["weidmann_mps"]) < 0.3 for r in ring)
    doors = sorted((r for r in rows if r["scenario"] == "bottleneck"), key=lambda r: r["width_m"])
    assert len(doors) == 2 and 0 < doors[0]["flow_per_s"] < doors[1]["flow_per_s"]
    assert all(r["passed"] == 60 for r in doors), "every room empties"
    assert 0 < doors[1]["emptied_s"] < doors[0]["emptied_s"] < scenarios.BOTTLENECK_S, "the wider door sooner"
    (counter,) = [r for r in rows if r["scenario"] == "counterflow"]
    assert 0 <= counter["lane_order_mixed"] < counter["lane_order"] <= 1 and counter["bidirectional_flow"] > 0
    assert counter["agents"] == 80 and counter["passed"] >= counterflow_seeds.THROUGH * 80
    assert len(list(tmp_path.glob("scenario_*.png"))) == 4


def test_a_bottleneck_run_stops_once_the_room_is_empty():
    """The bottleneck runs until everyone has left (``BOTTLENECK_S`` at most): ten walkers and a 1.8 m door take
    seconds, not the 240 s, and the last crossing is timed."""
    from benchmarks import scenarios

    run = scenarios.run_ours(scenarios.bottleneck(1.8, seed=0, n=10))
    assert len(run.frames) < 60 * scenarios.RECORD_HZ
    m = scenarios.measure_bottleneck(run, 1.8)
    assert m["passed"] == 10 and 0 < m["emptied_s"] < len(run.frames) / scenarios.RECORD_HZ


def test_a_passage_whose_sample_lands_a_micrometre_past_the_line_is_counted():
    """Seed 0's 0.7 m door once showed 119 of 120 out though all had left: one walker's 10 Hz sample lay 3 um past
    the opening's line, within PedPy 1.5's 1e-5 m of it, so neither movement counted in its N(t). The count and
    the time the room empties come from each walker's first sample past the line: both walkers here pass."""
    from benchmarks import scenarios

    track = np.array([-0.2, 0.0, 0.100003, 0.3])
    frames = [(np.array([7, 8]), np.array([[x, 0.0], [x - 0.25, 0.1]])) for x in track]
    run = scenarios.Run(frames + [(np.array([8]), np.array([[0.3, 0.1]]))], 0.1, 2)
    m = scenarios.measure_bottleneck(run, 0.7)
    assert m["passed"] == 2 and m["emptied_s"] == pytest.approx(0.4)
    np.testing.assert_allclose(scenarios.passage_times(run, 0.1), [0.2, 0.4])


def test_a_corridor_crowd_heads_for_its_end_and_never_reaches_a_goal_before_it_leaves():
    """The counterflow's walkers head straight along the corridor for their end (not converging on its middle),
    and a leaving scenario whose goal is not past its exit (where an arrival would turn agents back) is refused."""
    from benchmarks import scenarios

    scn = scenarios.counterflow(seed=0, per_side=5)
    field = scenarios.ends_field(scn.goal_points, -16.0, -2.0, 0.5, (8, 64))
    x = -16.0 + (np.arange(64) + 0.5) * 0.5
    east, west = np.broadcast_to(0.5 * np.pi, (8, 64)), np.broadcast_to(1.5 * np.pi, (8, 64))  # +x, -x
    np.testing.assert_allclose(field.heading[0], np.where(x < 15.5, east, west), rtol=1e-6)
    np.testing.assert_allclose(field.heading[1], np.where(x < -15.5, east, west), rtol=1e-6)
    np.testing.assert_allclose(field.distance[0], np.broadcast_to(np.abs(15.5 - x), (8, 64)), rtol=1e-6)
    with pytest.raises(InvalidValueError, match="beyond an exit"):
        scenarios.Scenario("short", [], (-16.0, -2.0, 16.0, 2.0), np.zeros((0, 2)), np.zeros(0),
                           np.array([(15.0, 0.0)]), np.zeros(0, int), False, 10.0, exit_x=(-14.5, 14.5))


def test_the_scenarios_benchmark_refuses_unknown_or_mistyped_settings(capsys):
    from benchmarks import scenarios

    for item, says in (("warp=2", "has no 'warp'"), ("resteer=1.5", "resteer takes int values"),
                       ("sight=far", "sight takes float values")):
        with pytest.raises(SystemExit):
            scenarios.main(["--quick", "--methods", "ours", "--set", item])
        assert says in capsys.readouterr().err


def test_the_steering_ab_calls_both_kernels_on_fresh_copies_of_one_captured_crowd(tmp_path):
    """The A/B leaves the captured inputs as they were (each call steers its own copy of what steer writes: a
    shared one would steer already steered steps), and the kernel does change some steps there, so the check
    bites; one kernel twice gives the same steps. The command's row, against HEAD with the kernels file as
    committed, reports identical outputs, for the steering and for the cell list's sort; a commit that does not
    exist is refused by name."""
    import subprocess

    from benchmarks import steer_ab
    from systems.inter_collision.kernels import steer

    inputs, _ = steer_ab.captured_inputs(2000, 3.0)
    before = {key: inputs[key].copy() for key in steer_ab.WRITTEN}
    timings, outputs = steer_ab.compare(inputs, {"a": steer, "b": steer}, rounds=3)
    assert all(np.array_equal(inputs[key], before[key]) for key in steer_ab.WRITTEN)
    assert not np.array_equal(outputs["a"]["step"], before["step"])
    assert np.array_equal(outputs["a"]["step"], outputs["b"]["step"]) and len(timings["a"].samples) == 3

    committed = subprocess.run(["git", "diff", "--quiet", "HEAD", "--", steer_ab.KERNELS], cwd=steer_ab.ROOT)
    path = tmp_path / "ab.json"
    assert steer_ab.main(["--quick", "--json", str(path)]) == 0
    (row,) = json.loads(path.read_text())["rows"]
    assert row["agents"] == 2000 and row["ms_rev"] > 0 and row["ms_tree"] > 0 and row["kernel"] == "steer"
    assert 0 < row["ratio_low"] <= row["ratio_tree_over_rev"] <= row["ratio_high"]
    if committed.returncode == 0:
        assert row["identical"] and row["max_step_diff_m"] == 0.0
    assert steer_ab.main(["--quick", "--kernel", "register", "--json", str(path)]) == 0
    (row,) = json.loads(path.read_text())["rows"]
    assert row["kernel"] == "register" and row["ms_tree"] > 0 and "max_step_diff_m" not in row
    if committed.returncode == 0:
        assert row["identical"]
    with pytest.raises(SystemExit, match="no systems/inter_collision/kernels.py at 'no-such-commit'"):
        steer_ab.main(["--quick", "--against", "no-such-commit"])


def test_the_navigation_commits_ab_steps_a_worktree_and_this_tree_in_turn(tmp_path):
    """Against HEAD (a worktree of it) with this tree: a row per system and timed part with both times and the
    paired ratio inside its interval; with the tree as committed the two crowds are the same bit for bit after
    the walk and at the end (so a change meant to be exact can be checked); a commit that does not exist is
    refused by name before any worker starts."""
    import subprocess

    from benchmarks import navigation_commits
    from benchmarks.revisions import ROOT

    with pytest.raises(SystemExit, match="no commit 'no-such-commit'"):
        navigation_commits.main(["--quick", "--against", "no-such-commit"])
    with pytest.raises(SystemExit):  # a bad setting: refused by the parser, before any worktree
        navigation_commits.main(["--quick", "--set", "rerouting=later"])
    committed = subprocess.run(["git", "diff", "--quiet", "HEAD"], cwd=ROOT)
    worktrees = subprocess.run(["git", "worktree", "list"], cwd=ROOT, capture_output=True, text=True).stdout
    path = tmp_path / "commits.json"
    assert navigation_commits.main(["--quick", "--set", "rerouting=spread", "--json", str(path)]) == 0
    rows = {row["name"]: row for row in json.loads(path.read_text())["rows"]}
    assert {navigation_commits.SIMULATE, "Goals", "InterCollision", "InterCollision.steer"} <= set(rows)
    for row in rows.values():
        assert row["agents"] == 2000 and row["ms_rev"] >= 0 and row["ms_tree"] >= 0
        assert row["settings"] == {"rerouting": "spread"}
        if row["ms_rev"] > 0:  # the ratio of the means, for a system that runs in some rounds only
            assert row["means_tree_over_rev"] == pytest.approx(row["ms_tree"] / row["ms_rev"])
        if row["ratio_tree_over_rev"] is not None:  # both ran in every round
            assert 0 < row["ratio_low"] <= row["ratio_q1"] <= row["ratio_tree_over_rev"] <= row["ratio_q3"]
            assert row["ratio_q3"] <= row["ratio_high"]
    assert rows["InterCollision.steer"]["ratio_tree_over_rev"] is not None
    total = rows[navigation_commits.SIMULATE]
    assert total["rounds"] == 3 and total["steps"] == 4 and total["ns_per_agent_step_tree"] > 0
    for side in ("rev", "tree"):  # single steps: 12 a side, the slowest no less than the 99th percentile
        assert 0 < total[f"step_median_{side}"] <= total[f"step_p99_{side}"] <= total[f"step_max_{side}"]
        assert total[f"step_max_{side}"] >= max(total[f"rounds_ms_{side}"]) * (1 - 1e-9)  # a round's mean: at most
        # its slowest step (to the rounding of a sum of means against a mean of sums)
    if committed.returncode == 0:
        assert total["same_after_walk"] and total["same_at_end"]
    assert subprocess.run(["git", "worktree", "list"], cwd=ROOT, capture_output=True, text=True).stdout == worktrees


def test_the_column_floor_passes_over_each_systems_columns_and_leaves_the_world_as_it_was(tmp_path):
    """The floor pass reads and writes back exactly a system's declared columns (the state hash unchanged, the MB
    those columns' rows, a written one twice); the command gives a row per SIMULATE system with its ms, its floor
    and, for one that ran in every round, the ratio inside its range."""
    from benchmarks import column_floor
    from benchmarks.navigation import build

    world = build(500)
    before = world.state_hash()
    ms, mb = column_floor.floor_ms(world, ("position", "speed", "no_such_column"), ("step",))
    assert world.state_hash() == before and ms > 0
    assert mb == pytest.approx(500 * (12 + 4 + 2 * 12) / 1e6)
    assert column_floor.words_of(world.agents["speed"]).dtype == np.uint32
    with pytest.raises(ValueError, match="contiguous"):
        column_floor.words_of(world.agents["position"][:, :2])
    path = tmp_path / "floor.json"
    assert column_floor.main(["--quick", "--json", str(path)]) == 0
    rows = {row["system"]: row for row in json.loads(path.read_text())["rows"]}
    assert {"Goals", "HeightmapAvoidance", "InterCollision", "Locomotion", "Facing"} <= set(rows)
    for name in ("Goals", "HeightmapAvoidance", "InterCollision", "Locomotion", "Facing"):
        row = rows[name]
        assert row["ms"] > 0 and row["floor_ms"] > 0 and row["columns_mb"] > 0
        assert 0 < row["ratio_low"] <= row["ratio_over_floor"] <= row["ratio_high"]
    assert rows["Locomotion"]["columns"].split() == ["position", "step", "anim_phase", "template", "moved",
                                                     "velocity"]


def test_the_settings_ab_times_two_crowds_in_turn_and_refuses_bad_settings(tmp_path, capsys):
    """Each crowd walks with its own settings (so the two crowds part: the override took effect), the command
    writes one row per crowd with the paired ratio inside its interval and each crowd's quality, and a missing,
    unknown or mistyped --set is refused by name."""
    from benchmarks import settings_ab
    from systems.navigation_settings import NavigationSettings

    base, _ = settings_ab.walked(500, 1.0, {})
    other, quality = settings_ab.walked(500, 1.0, {"resteer": 1})
    assert other.resource(NavigationSettings).resteer == 1 and base.resource(NavigationSettings).resteer != 1
    assert not np.array_equal(base.agents["position"], other.agents["position"])
    assert 0 <= quality["stuck"] <= 500 and math.isfinite(quality["mean_progress"])
    cells, _ = settings_ab.walked(500, 0.0, {}, {"grid_cell": 1.5})  # a plugin number: the collision grid's cell
    assert cells.resource(CollisionGrid).cell == 1.5 != base.resource(CollisionGrid).cell
    for world in (base, other, cells):
        world.close()
    path = tmp_path / "settings_ab.json"
    assert settings_ab.main(["--quick", "--set", "resteer=1", "--json", str(path)]) == 0
    rows = json.loads(path.read_text())["rows"]
    assert [r["crowd"] for r in rows] == ["base", "set"] and rows[1]["settings"] == "resteer=1"
    assert all(r["simulate_ms"] > 0 and 0 < r["grid_ms"] <= r["simulate_ms"] * 1.5 for r in rows)
    assert 0 < rows[1]["ratio_low"] <= rows[1]["ratio_set_over_base"] <= rows[1]["ratio_high"]
    for argv, says in (([], "give at least one --set"), (["--set", "warp=2"], "has no 'warp'"),
                       (["--set", "resteer=1.5"], "resteer takes int values"),
                       (["--plugin", "city=x"], "NavigationPlugin has no 'city'"),
                       (["--plugin", "grid_cell=wide"], "grid_cell takes float values"),
                       (["--plugin", "grid_cell=0"], "collision grid needs cell > 0"),
                       (["--set", "resteer=2", "--agents", "10"], "must hold at least one")):
        with pytest.raises(SystemExit):
            settings_ab.main(["--quick", *argv] if "--agents" not in argv else argv)
        assert says in capsys.readouterr().err


def test_the_counterflow_census_counts_the_seeds_that_jam_for_the_defaults_and_a_variant(tmp_path, capsys):
    """A row per seed and variant (the defaults first, their time ratio 1), passed within the agents and jammed
    exactly when fewer than 95% passed, and when 95% and all had left; bad overrides and counts are refused by
    name."""
    from benchmarks import counterflow_seeds, scenarios

    path = tmp_path / "census.json"
    assert counterflow_seeds.main(["--quick", "--set", "look_behind=0.5", "--json", str(path)]) == 0
    rows = json.loads(path.read_text())["rows"]
    assert [r["variant"] for r in rows] == ["defaults"] * 2 + ["look_behind=0.5"] * 2
    assert [r["seed"] for r in rows] == [0, 1, 0, 1] and rows[0]["time_ratio"] == 1.0
    assert all(0 <= r["passed"] <= r["agents"] == 20 and r["jammed"] == (r["passed"] < 19) for r in rows)
    for r in rows:  # the lane order of each seed while its middle is busy, and the same crowd's groups shuffled
        assert all(0.0 <= r[key] <= 1.0 or math.isnan(r[key]) for key in ("lane_order", "lane_order_mixed"))
    assert any(r["lane_order"] > r["lane_order_mixed"] for r in rows), "lanes form on some seed"
    for r in rows:  # when 95% and all had left: in order, within the run, all out exactly when all passed
        assert r["seconds"] == 60.0 and 0.0 < r["through_out_s"] <= r["all_out_s"] <= 60.0
        assert math.isfinite(r["all_out_s"]) == (r["passed"] == r["agents"])
    assert counterflow_seeds.jammed([(80, 80, 0.1), (75, 80, 0.1), (76, 80, 0.1)]) == [1]
    step = scenarios.record_every(scenarios.DT) * scenarios.DT  # the times of recorded frames
    ids = [np.arange(k) for k in (20, 20, 5, 1, 1, 0)]  # 20 agents: 95% (19) out at frame 3, all at frame 5
    run = scenarios.Run([(i, np.zeros((len(i), 2))) for i in ids], 0.1, 20)
    assert counterflow_seeds.out_times(run) == pytest.approx((3 * step, 5 * step))
    through, everyone = counterflow_seeds.out_times(scenarios.Run(run.frames[:5], 0.1, 20))  # the last never left
    assert through == pytest.approx(3 * step) and math.isnan(everyone)
    assert math.isnan(counterflow_seeds.max_of_finite([math.nan])) and counterflow_seeds.max_of_finite(
        [2.0, math.nan, 3.0]) == 3.0
    assert math.isnan(counterflow_seeds.mean_of_finite([math.nan])) and counterflow_seeds.mean_of_finite(
        [0.5, math.nan, 0.7]) == pytest.approx(0.6)
    for argv, says in ((["--set", "warp=1"], "has no 'warp'"), (["--set", "look_behind=-1"], "look_behind must be"),
                       (["--plugin", "grid_cell=0"], "collision grid needs cell > 0"),
                       (["--seeds", "0"], "at least 1"), (["--seconds", "nan"], "--seconds must be a positive")):
        with pytest.raises(SystemExit):
            counterflow_seeds.main(["--quick", *argv])
        assert says in capsys.readouterr().err


@pytest.mark.parametrize("argv, says", [(["--plugin", "warp=1"], "NavigationPlugin has no 'warp'"),
                                         (["--plugin", "grid_cell=wide"], "grid_cell takes float values"),
                                         (["--set", "sight=-1"], "sight must be a positive number")])
def test_the_navigation_benchmark_refuses_unknown_or_bad_overrides_by_name(argv, says, capsys):
    """--set (NavigationSettings) and --plugin (NavigationPlugin's numbers) are checked before any crowd is built."""
    from benchmarks import navigation

    with pytest.raises(SystemExit):
        navigation.main(["--quick", *argv])
    assert says in capsys.readouterr().err


def test_the_navigation_benchmark_times_the_mean_median_and_slowest_step_over_whole_reroute_periods():
    """Our timed steps span whole periods of the rerouting (its batches land on some steps only, so the mean
    counts each in proportion): the slowest step is at least the median and the mean, and the systems' means,
    the rerouting's among them, add up to SIMULATE's."""
    from benchmarks import navigation

    world = navigation.build(2000)  # the smallest city the benchmark builds (--quick)
    timed = navigation.timed_steps(world, 2000)
    assert timed % round(world.resource(navigation.NavigationSettings).reroute / navigation.DT) == 0
    rows, timing = navigation.run_ours(world, [0.2], timed=timed)
    world.close()
    assert [row["t_s"] for row in rows] == [pytest.approx(0.2)]
    assert 0 < timing["median_step_ms"] <= timing["p99_step_ms"] <= timing["worst_step_ms"]
    assert timing["simulate_ms"] <= timing["worst_step_ms"]
    assert timing["simulate_ms"] == pytest.approx(sum(timing["per_system"].values()))
    assert timing["per_system"]["Congestion"] > 0


def test_the_threads_benchmark_times_one_thread_against_all_and_states_what_a_world_does(tmp_path, capsys):
    """One row per count with both times, the paired ratio inside its interval and the thread count a default
    world steps that crowd on (one below engine.threads.PARALLEL_FROM); a city too small to build is refused."""
    from benchmarks import threads
    from engine.threads import PARALLEL_FROM

    path = tmp_path / "threads.json"
    assert threads.main(["--quick", "--json", str(path)]) == 0
    (row,) = json.loads(path.read_text())["rows"]
    assert row["agents"] == 1000 < PARALLEL_FROM and row["world_steps_on"] == 1
    assert row["one_thread_ms"] > 0 and row["all_threads_ms"] > 0
    assert 0 < row["ratio_low"] <= row["ratio_all_over_one"] <= row["ratio_high"]
    with pytest.raises(SystemExit):
        threads.main(["--counts", "500"])
    assert "at least 1000" in capsys.readouterr().err


def test_the_compile_time_rows_take_medians_sum_the_small_kernels_and_check_the_steps():
    """benchmarks.compile_time's rows from two rounds a side: each kernel's median, the kernels under SHOWN s on
    both sides summed in one row, the totals, the steps' hashes compared; bad sizes and commits refused by name."""
    from benchmarks import compile_time

    def side(own, hash_):
        return [{"kernels": k, "build_s": 1.0, "steps_s": s, "hash": hash_} for k, s in zip(own, (2.0, 4.0))]

    old = side([{"steer": 10.0, "tiny": 0.1}, {"steer": 12.0, "tiny": 0.3}], "h")
    new = side([{"steer": 5.0, "tiny": 0.2, "split": 1.0}, {"steer": 7.0, "tiny": 0.2, "split": 3.0}], "h")
    report = Report("benchmarks.compile_time")
    compile_time.rows(report, "HEAD", old, new, {"kernels": {"late": 0.5}, "build_s": 0.25, "steps_s": 0.5}, 100)
    rows = {row["kernel"]: row for row in report.rows}
    assert list(rows)[:2] == ["steer", "split"]  # largest first on this tree's side
    assert rows["steer"]["s_rev"] == 11.0 and rows["steer"]["s_tree"] == 6.0
    assert rows["steer"]["ratio"] == pytest.approx(6.0 / 11.0)
    assert rows["split"]["s_rev"] == 0.0 and rows["split"]["ratio"] is None  # new on this tree: no ratio
    assert rows["(1 others)"]["s_rev"] == pytest.approx(0.2) and rows["(1 others)"]["s_tree"] == pytest.approx(0.2)
    total = rows["(every kernel)"]
    assert total["s_rev"] == pytest.approx(11.2) and total["s_tree"] == pytest.approx(8.2) and total["same_steps"]
    assert total["rounds"] == 2
    steps = rows["(build and steps)"]
    assert steps["s_rev"] == steps["s_tree"] == 4.0 and steps["warm_s"] == 0.75 and steps["warm_compiled"] == 1
    report = Report("benchmarks.compile_time")
    compile_time.rows(report, "HEAD", old, side([{"steer": 5.0}, {"steer": 6.0}], "other"), new[0], 100)
    assert not next(r for r in report.rows if r["kernel"] == "(every kernel)")["same_steps"]
    with pytest.raises(SystemExit):
        compile_time.main(["--rounds", "0"])
    with pytest.raises(SystemExit, match="no commit 'no-such-commit'"):
        compile_time.main(["--against", "no-such-commit"])
