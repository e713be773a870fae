"""SIMULATE's time of a commit against this tree on one navigation crowd, interleaved in two live processes.

Whole navigation runs on this host drift by more than most changes, even
back to back (``docs/navigation_speed.md``), and ``benchmarks.steer_ab``,
``reroute_ab`` and ``settings_ab`` compare within one tree (one file at
another commit, or two settings). This compares whole trees: REV is
checked out into a temporary git worktree; one worker process runs there
and one in this tree. Each builds the default city crowd of
``benchmarks.navigation`` (``--agents``, seed 0) and walks it
``--seconds`` of simulated time (20 by default: past the start-up; both with
the ``--set`` overrides of :class:`NavigationSettings`), REV's
first, then this tree's, never both at once. Then the driver asks each in
turn (REV first, ``--rounds`` rounds) to step ``--steps`` more (48 rounds
of 2 by default: the host's speed changes by 10-30% within seconds, so
many short rounds cancel it better than a few long ones) and report
every SIMULATE system's mean ms a step, and the timed parts of systems
(:attr:`engine.system.System.parts`), with SIMULATE's time in each step
(its median, 99th percentile and slowest over all timed steps of a side:
what a frame pays, where a system that runs now and then, such as the
rerouting at once, shows). Only one process steps at a time
(the other waits on its input), and the ratio taken within each round
cancels the host's drift (:func:`benchmarks.protocol.paired_ratio`; its
median, quartiles and range over the rounds are given; the ms are means
over every timed step, so a system that runs every 16 steps counts in
proportion). Such a system runs in a few rounds only (both crowds in the
same ones, as they take the same steps), so its median ratio is that of
the rounds it skipped: the ratio of its two means is its measure. The
workers report their world's state hash after the walk and at the end, so
a change meant to be exact is checked to be: the two crowds took the same
steps bit for bit. A REV's worktree has no numba cache: its kernels
compile first.

    python -m benchmarks.navigation_commits [--against REV] [--agents N] [--seconds S] [--rounds R] [--steps K]
                                            [--set NAME=VALUE ...] [--json PATH] [--quick]
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.protocol import (Report, Timing, arguments, checked_crowd_rounds, crowd_rounds,  # noqa: E402
                                 paired_ratio)
from benchmarks.revisions import ROOT, worktree  # noqa: E402
from engine.errors import InvalidValueError  # noqa: E402
from systems.navigation_settings import NavigationSettings  # noqa: E402

WORKER = r'''
import json, sys
sys.path.insert(0, ".")
from benchmarks.navigation import DT, build
n, seconds, settings = int(sys.argv[1]), float(sys.argv[2]), json.loads(sys.argv[3])
world = build(n, settings=settings)
for _ in range(round(seconds / DT)):
    world.step(DT)
import numba
print(json.dumps({"hash": world.state_hash(), "threads": numba.get_num_threads()}), flush=True)
for line in sys.stdin:
    steps = int(line)
    if steps == 0:
        break
    ms, each = {}, []
    for _ in range(steps):
        world.step(DT)
        each.append(sum(world.timings.values()))
        for name, value in world.timings.items():
            ms[name] = ms.get(name, 0.0) + value / steps
        for system in world.active_systems:
            for part, value in getattr(system, "parts", {}).items():
                key = f"{system.label()}.{part}"
                ms[key] = ms.get(key, 0.0) + value / steps
    ms["_steps"] = each
    print(json.dumps(ms), flush=True)
print(json.dumps({"hash": world.state_hash()}), flush=True)
'''
SIMULATE = "(SIMULATE)"  # the systems' sum; a part's name has a dot


class Worker:
    """The worker process in ``tree``: the crowd walked (:attr:`ready`), then :meth:`step` on demand."""

    def __init__(self, tree: Path, agents: int, seconds: float, settings: dict | None = None) -> None:
        self.tree = tree
        self.process = subprocess.Popen([sys.executable, "-c", WORKER, str(agents), str(seconds),
                                         json.dumps(settings or {})], cwd=tree, stdin=subprocess.PIPE,
                                        stdout=subprocess.PIPE, text=True)
        self.ready = self._answer()

    def _answer(self) -> dict:
        """The worker's next JSON line (lines that are not JSON, a commit's own prints, are passed on)."""
        for line in self.process.stdout:
            if line.startswith("{"):
                return json.loads(line)
            print(line, end="")
        raise SystemExit(f"navigation_commits: the worker in {str(self.tree)!r} stopped "
                         f"(exit {self.process.wait()}); its error is above")

    def step(self, steps: int) -> tuple[dict[str, float], list[float]]:
        """Mean ms a step over ``steps`` more, by system and part, and their SIMULATE sum; and SIMULATE's ms in
        each of those steps."""
        self.process.stdin.write(f"{steps}\n")
        self.process.stdin.flush()
        ms = self._answer()
        each = ms.pop("_steps")
        ms[SIMULATE] = sum(value for name, value in ms.items() if "." not in name)
        return ms, each

    def finish(self) -> str:
        """The world's state hash at the end; the process has exited."""
        self.process.stdin.write("0\n")
        self.process.stdin.flush()
        done = self._answer()
        self.process.wait(timeout=60)
        return done["hash"]

    def kill(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()


def compare(old: Worker, new: Worker, rounds: int,
            steps: int) -> tuple[dict[str, tuple[Timing, Timing]], tuple[list[float], list[float]]]:
    """Each worker stepped ``steps`` steps per round, old first, for ``rounds`` rounds: per name (a system, a
    part, :data:`SIMULATE`), the old and the new mean ms a step of each round; and SIMULATE's ms in every step
    of each (old, new)."""
    samples: dict[str, tuple[list[float], list[float]]] = {}
    each: tuple[list[float], list[float]] = ([], [])
    for _ in range(rounds):
        for side, worker in enumerate((old, new)):
            means, steps_ms = worker.step(steps)
            each[side].extend(steps_ms)
            for name, ms in means.items():
                samples.setdefault(name, ([], []))[side].append(ms)
    return {name: (Timing(tuple(a)), Timing(tuple(b))) for name, (a, b) in samples.items()
            if len(a) == rounds and len(b) == rounds}, each


def main(argv: list[str] | None = None) -> int:
    parser = arguments("SIMULATE's time of a commit against this tree on one navigation crowd, interleaved")
    parser.add_argument("--against", default="HEAD", metavar="REV", help="the commit to compare with (HEAD)")
    crowd_rounds(parser, agents=1_000_000, rounds=48, steps=2,
                 steps_help="steps a round, per side (2: this host's speed changes by 10-30%% within seconds, so "
                            "many short rounds cancel it better than a few long ones)")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        help="override one of the NavigationSettings, for both crowds (rerouting=spread, ...)")
    args = parser.parse_args(argv)
    checked_crowd_rounds(parser, args, quick=(2_000, 0.5, 3, 4))
    try:
        overrides = NavigationSettings.overrides(args.set)
    except InvalidValueError as error:
        parser.error(str(error))
    report = Report("benchmarks.navigation_commits")
    with worktree(args.against) as tree:
        workers: list[Worker] = []
        try:
            workers.append(Worker(tree, args.agents, args.seconds, overrides))
            workers.append(Worker(ROOT, args.agents, args.seconds, overrides))
            old, new = workers
            timings, each = compare(old, new, args.rounds, args.steps)
            walked_same = old.ready["hash"] == new.ready["hash"]
            ended_same = old.finish() == new.finish()
        finally:
            for worker in workers:
                worker.kill()
    for name, (a, b) in timings.items():
        timed = min(a.samples) > 0 and min(b.samples) > 0  # a system that did not run in a round (SpatialSort)
        ratio, low, high = paired_ratio(b, a) if timed else (None, None, None)
        q1, q3 = np.percentile(np.divide(b.samples, a.samples), [25, 75]).tolist() if timed else (None, None)
        ms_rev, ms_tree = float(np.mean(a.samples)), float(np.mean(b.samples))  # over every timed step
        row = report.add(agents=args.agents, name=name, against=args.against, settings=overrides, ms_rev=ms_rev,
                         ms_tree=ms_tree,
                         means_tree_over_rev=ms_tree / ms_rev if ms_rev > 0 else None, ratio_tree_over_rev=ratio,
                         ratio_q1=q1, ratio_q3=q3, ratio_low=low, ratio_high=high)
        if name == SIMULATE:
            for side, values in (("rev", each[0]), ("tree", each[1])):  # single steps: what a frame pays
                row.update({f"step_median_{side}": float(np.median(values)),
                            f"step_p99_{side}": float(np.percentile(values, 99)), f"step_max_{side}": max(values)})
            row.update(rounds_ms_rev=list(a.samples), rounds_ms_tree=list(b.samples),
                       ns_per_agent_step_rev=ms_rev * 1e6 / args.agents,
                       ns_per_agent_step_tree=ms_tree * 1e6 / args.agents, walked_s=args.seconds,
                       rounds=args.rounds, steps=args.steps, threads_rev=old.ready["threads"],
                       threads_tree=new.ready["threads"], same_after_walk=walked_same, same_at_end=ended_same)
    print("mean ms a step over the timed steps and their ratio (the measure for a system that runs in some rounds "
          "only, as the rerouting); the ratio tree / REV within each round: median, quartiles, range")
    if overrides:
        print(f"both crowds' settings changed: {overrides}")
    report.print(columns=["name", "ms_rev", "ms_tree", "means_tree_over_rev", "ratio_tree_over_rev", "ratio_q1",
                          "ratio_q3", "ratio_low", "ratio_high"])
    total = next(row for row in report.rows if row["name"] == SIMULATE)
    print(f"SIMULATE {total['ns_per_agent_step_rev']:.1f} ns per agent-step at {args.against} against "
          f"{total['ns_per_agent_step_tree']:.1f} in this tree ({args.agents:,} agents after {args.seconds:g} s, "
          f"{total['threads_tree']} thread(s)); the crowds the same bit for bit after the walk: {walked_same}, "
          f"at the end: {ended_same}")
    sides = []
    for label, side in ((args.against, "rev"), ("this tree", "tree")):
        median, p99, slowest = (total[f"step_{what}_{side}"] for what in ("median", "p99", "max"))
        sides.append(f"{label} {median:.2f} / {p99:.2f} / {slowest:.2f} ({p99 / median:.2f}x at the 99th)")
    print("SIMULATE's single steps, median / 99th percentile / slowest ms: " + "; ".join(sides))
    report.write(args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
