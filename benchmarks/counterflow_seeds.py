"""How often the counterflow corridor jams: the 40-a-side scenario of ``benchmarks.scenarios`` on many seeds.

One seed of a counterflow says little: two groups meeting head-on in a
4 m corridor either form lanes and pass or lock, and which happens turns
on small differences (a change that moves no figure of the other
scenarios can turn one seed's 80 of 80 into 47). This runs our shipped
SIMULATE systems on seeds 0 .. N-1 (each seed places the crowd anew) and
counts the seeds that jam: fewer than ``THROUGH`` of the agents leave the
corridor in its 60 s (``--seconds``), and gives each seed's lane order while
the middle is busy (Phi of ``benchmarks.scenarios``, beside Phi of the same
positions with the two groups shuffled: what no lanes give at that density)
and when ``THROUGH`` of them, and all, had left (a seed short at 60 s may be
slow rather than locked: run it longer to tell). With ``--set`` / ``--plugin`` the same seeds run
again with those overrides in the same process, the defaults the
baseline: per seed passed by both, and the variant's time per step over
the defaults'.

    python -m benchmarks.counterflow_seeds [--seeds N] [--per-side K] [--seconds S] [--set NAME=VALUE]
                                           [--plugin NAME=VALUE] [--json PATH] [--quick]
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks import scenarios  # noqa: E402
from benchmarks.protocol import Report, arguments  # noqa: E402
from engine.errors import InvalidValueError  # noqa: E402
from systems.navigation import NavigationPlugin  # noqa: E402
from systems.navigation_settings import NavigationSettings  # noqa: E402

THROUGH = 0.95  # a seed jams when fewer than this share of its agents leave the corridor


def out_times(run: scenarios.Run) -> tuple[float, float]:
    """The first recorded times (s) by which ``THROUGH`` of the run's agents, and all of them, had left the
    corridor; nan for one the run never reached."""
    left = np.array([run.agents - len(ids) for ids, _ in run.frames])
    every = scenarios.record_every(scenarios.DT) * scenarios.DT  # s between recorded frames
    times = []
    for wanted in (THROUGH * run.agents, run.agents):  # the share as :func:`jammed` compares it
        reached = np.flatnonzero(left >= wanted)
        times.append(float(reached[0] * every) if reached.size else math.nan)
    return times[0], times[1]


def census(seeds: range, per_side: int, settings: dict, plugin: dict,
           seconds: float = 60.0) -> list[tuple[int, int, float, float, float, float, float]]:
    """(passed, agents, ms a step, Phi busy, Phi mixed, s until ``THROUGH`` left, s until all left) of ours on
    each seed's counterflow of ``seconds``, with ``settings`` / ``plugin`` overrides (Phi nan: the middle never
    got busy; a time nan: not within the run)."""
    scenarios.OURS.clear()
    scenarios.OURS_PLUGIN.clear()
    scenarios.OURS.update(settings)
    scenarios.OURS_PLUGIN.update(plugin)
    try:
        rows = []
        for seed in seeds:
            scn = scenarios.counterflow(seed, per_side, seconds)
            run = scenarios.run_ours(scn)
            lanes = scenarios.measure_counterflow(run, scn, {})
            rows.append((lanes["passed"], run.agents, run.step_ms, lanes["phi_busy"], lanes["phi_mixed"],
                         *out_times(run)))
        return rows
    finally:
        scenarios.OURS.clear()
        scenarios.OURS_PLUGIN.clear()


def _of_finite(reduce, values) -> float:
    """``reduce`` (np.mean, np.max) of the finite values, nan if none."""
    values = np.asarray(values, float)
    return float(reduce(values[np.isfinite(values)])) if np.isfinite(values).any() else math.nan


def mean_of_finite(values) -> float:
    """The mean of the finite values, nan if none (a seed whose middle never got busy has no Phi)."""
    return _of_finite(np.mean, values)


def max_of_finite(values) -> float:
    """The largest of the finite values, nan if none (a seed that never emptied has no time)."""
    return _of_finite(np.max, values)


def jammed(rows: list[tuple]) -> list[int]:
    """The indices of the rows (passed, agents, ...) where fewer than ``THROUGH`` of the agents passed."""
    return [k for k, (passed, agents, *_) in enumerate(rows) if passed < THROUGH * agents]


def main(argv: list[str] | None = None) -> int:
    parser = arguments("the 40-a-side counterflow on many seeds: how many jam, defaults against overrides")
    parser.add_argument("--seeds", type=int, default=40, help="seeds 0 .. N-1 (default 40)")
    parser.add_argument("--per-side", type=int, default=40, help="agents starting at each end (default 40)")
    parser.add_argument("--seconds", type=float, default=60.0,
                        help="how long each corridor runs; a seed jams when fewer than 95%% left by then (default 60)")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        help="the variant: one of our NavigationSettings overridden")
    parser.add_argument("--plugin", action="append", default=[], metavar="NAME=VALUE",
                        help="the variant: one of our NavigationPlugin's numbers (grid_cell, ...) overridden")
    args = parser.parse_args(argv)
    if args.seeds < 1 or args.per_side < 1:
        parser.error(f"--seeds and --per-side must be at least 1, got {args.seeds} and {args.per_side}")
    if not (math.isfinite(args.seconds) and args.seconds > 0):
        parser.error(f"--seconds must be a positive number, got {args.seconds}")
    try:
        variant = NavigationSettings.overrides(args.set), NavigationPlugin.overrides(args.plugin)
    except InvalidValueError as error:
        parser.error(str(error))
    seeds = range(2 if args.quick else args.seeds)
    per_side = 10 if args.quick else args.per_side
    runs = {"defaults": ({}, {})}
    if any(variant):
        runs[" ".join(args.set + args.plugin)] = variant
    started = time.perf_counter()
    try:  # the variant first, so a value its own check refuses (a 0 m cell) is reported before the long part
        results = {name: census(seeds, per_side, *runs[name], args.seconds) for name in reversed(runs)}
    except InvalidValueError as error:
        parser.error(str(error))
    report = Report("benchmarks.counterflow_seeds")
    names = list(runs)
    stuck = {name: set(jammed(results[name])) for name in names}
    print(f"counterflow corridor, {per_side} a side, seeds 0-{seeds[-1]}: agents through in {args.seconds:g} s "
          f"(jammed: fewer than {THROUGH:.0%}), and the s by which {THROUGH:.0%} and all had left")
    print(f"{'seed':>4} " + " ".join(f"{name + ': through, Phi, mixed, out s':>50}" for name in names))
    for k, seed in enumerate(seeds):
        cells = [f"{results[n][k][0]:>3}/{results[n][k][1]:<3} {results[n][k][3]:5.2f} {results[n][k][4]:5.2f} "
                 f"{results[n][k][5]:6.1f} {results[n][k][6]:6.1f}" + (" jammed" if k in stuck[n] else "       ")
                 for n in names]
        print(f"{seed:>4} " + " ".join(f"{c:>50}" for c in cells))
    base_ms = np.mean([row[2] for row in results["defaults"]])
    print()
    for name in names:
        rows = results[name]
        ms = float(np.mean([row[2] for row in rows]))
        print(f"{name}: jammed on {len(stuck[name])} of {len(rows)} seeds {[seeds[k] for k in sorted(stuck[name])]}, "
              f"{sum(row[0] for row in rows)} of {sum(row[1] for row in rows)} through, lane order Phi "
              f"{mean_of_finite([row[3] for row in rows]):.2f} (mixed {mean_of_finite([row[4] for row in rows]):.2f}) "
              f"over the seeds, {ms:.3f} ms a step ({ms / base_ms:.2f}x the defaults'); {THROUGH:.0%} out by "
              f"{max_of_finite([row[5] for row in rows]):.1f} s and all by "
              f"{max_of_finite([row[6] for row in rows]):.1f} s on the seeds that got there "
              f"({sum(math.isfinite(row[6]) for row in rows)} emptied)")
        for k, (seed, (passed, agents, step_ms, phi, mixed, t_through, t_all)) in enumerate(zip(seeds, rows)):
            report.add(variant=name, seed=seed, per_side=per_side, seconds=args.seconds, passed=passed,
                       agents=agents, jammed=k in stuck[name], lane_order=phi, lane_order_mixed=mixed,
                       through_out_s=t_through, all_out_s=t_all, step_ms=step_ms, time_ratio=ms / base_ms)
    print(f"\n{time.perf_counter() - started:.0f} s")
    report.write(args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
