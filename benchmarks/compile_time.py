"""How long the navigation chain's kernels take to compile from an empty cache, this tree against a commit.

A clean clone (CI, a new user) has no numba cache, and every edit of
``engine/`` or ``systems/`` starts a new one (:mod:`engine.jit_cache`), so
the compile is paid on every such run: the steering kernel alone took
minutes. Each side runs in its own process with its own empty
``NUMBA_CACHE_DIR``: it builds the default city crowd of
``benchmarks.navigation`` (``--agents``) and takes ``--steps`` steps,
timing every kernel numba compiles (its own time, without the kernels it
calls compiled inside it; loading from the cache is not a compile). REV
(``--against``, HEAD by default) is checked out into a temporary git
worktree; the sides run one after the other (REV first), never at once,
``--rounds`` times. Then this tree runs once more on the cache its last
round filled: what a second run pays, and how many kernels it compiles
(0 when every kernel is cached; ``--cache`` times this tree alone on a given cache,
the CI check of that). The steps' state hashes say whether the two crowds
took the same steps bit for bit (a change meant to touch only the compile
must give True).

    python -m benchmarks.compile_time [--against REV] [--agents N] [--steps K] [--rounds R] [--cache DIR]
                                      [--json PATH] [--quick]
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.protocol import Report, arguments  # noqa: E402
from benchmarks.revisions import ROOT, worktree  # noqa: E402

DRIVER = r'''
import collections, json, sys, time
sys.path.insert(0, ".")
from numba.core import event
own, open_ = collections.defaultdict(float), []
class Timer(event.Listener):
    def on_start(self, ev):
        f = ev.data["dispatcher"].py_func
        open_.append((f"{f.__module__}.{f.__qualname__}", time.perf_counter()))
    def on_end(self, ev):
        name, began = open_.pop()
        took = time.perf_counter() - began
        own[name] += took
        if open_:  # compiled inside its caller's compile: the caller's own time leaves it out
            own[open_[-1][0]] -= took
event.register("numba:compile", Timer())
from benchmarks.navigation import DT, build
agents, steps = int(sys.argv[1]), int(sys.argv[2])
began = time.perf_counter()
world = build(agents)
built = time.perf_counter()
for _ in range(steps):
    world.step(DT)
print(json.dumps({"kernels": own, "build_s": built - began, "steps_s": time.perf_counter() - built,
                  "hash": world.state_hash()}), flush=True)
'''
SHOWN = 0.5  # s: kernels that took less on both sides are summed in one row


def run(tree: Path, agents: int, steps: int, cache: Path) -> dict:
    """One side's first run on the numba cache ``cache``: the driver's JSON (the kernels' own compile s)."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    done = subprocess.run([sys.executable, "-c", DRIVER, str(agents), str(steps)], cwd=tree, env=env,
                          capture_output=True, text=True)
    lines = [line for line in done.stdout.splitlines() if line.startswith("{")]
    if done.returncode != 0 or not lines:
        raise SystemExit(f"compile_time: the run in {str(tree)!r} failed (exit {done.returncode}):\n"
                         f"{done.stderr.strip()[-2000:]}")
    return json.loads(lines[-1])


def rows(report: Report, rev: str, old: list[dict], new: list[dict], warm: dict, agents: int) -> None:
    """The kernels' medians over the rounds, each side, largest first; then the totals and the warm run."""
    def median(runs: list[dict], name: str) -> float:
        return float(np.median([r["kernels"].get(name, 0.0) for r in runs]))

    names = sorted({name for r in old + new for name in r["kernels"]}, key=lambda k: -median(new, k))
    shown = [k for k in names if max(median(old, k), median(new, k)) >= SHOWN]
    rest = [k for k in names if k not in shown]
    for name, keys in [(k, [k]) for k in shown] + ([(f"({len(rest)} others)", rest)] if rest else []):
        a, b = (sum(median(runs, k) for k in keys) for runs in (old, new))
        report.add(kernel=name, against=rev, agents=agents, s_rev=a, s_tree=b, ratio=b / a if a > 0 else None)
    a, b = (float(np.median([sum(r["kernels"].values()) for r in runs])) for runs in (old, new))
    report.add(kernel="(every kernel)", against=rev, agents=agents, s_rev=a, s_tree=b, ratio=b / a if a > 0 else None,
               same_steps=len({r["hash"] for r in old + new}) == 1, rounds=len(new))
    a, b = (float(np.median([r["build_s"] + r["steps_s"] for r in runs])) for runs in (old, new))
    report.add(kernel="(build and steps)", against=rev, agents=agents, s_rev=a, s_tree=b, ratio=b / a,
               warm_s=warm["build_s"] + warm["steps_s"], warm_compiled=len(warm["kernels"]))


def main(argv: list[str] | None = None) -> int:
    parser = arguments("the navigation kernels' compile time from an empty numba cache, a commit against this tree")
    parser.add_argument("--against", default="HEAD", metavar="REV", help="the commit to compare with (HEAD)")
    parser.add_argument("--agents", type=int, default=2000, help="agents built (the compile does not depend on it)")
    parser.add_argument("--steps", type=int, default=2, help="steps taken (2: the kernels of the first and later)")
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--cache", type=Path, metavar="DIR",
                        help="time this tree alone on this numba cache (a warm one: what it still compiles)")
    args = parser.parse_args(argv)
    if args.quick:
        args.agents, args.steps, args.rounds = 500, 1, 1
    if args.agents < 1 or args.steps < 1 or args.rounds < 1:
        parser.error("--agents, --steps and --rounds must be at least 1")
    report = Report("benchmarks.compile_time")
    if args.cache is not None:
        warm = run(ROOT, args.agents, args.steps, args.cache)
        report.add(kernel="(build and steps)", cache=str(args.cache), agents=args.agents,
                   warm_s=warm["build_s"] + warm["steps_s"], warm_compiled=len(warm["kernels"]),
                   compiled=sorted(warm["kernels"]))
        report.print(columns=["kernel", "agents", "warm_s", "warm_compiled", "compiled"])
        report.write(args.json)
        return 0
    old, new = [], []
    with worktree(args.against) as tree, tempfile.TemporaryDirectory() as caches:
        for k in range(args.rounds):
            old.append(run(tree, args.agents, args.steps, Path(caches) / f"rev_{k}"))
            new.append(run(ROOT, args.agents, args.steps, Path(caches) / f"tree_{k}"))
        warm = run(ROOT, args.agents, args.steps, Path(caches) / f"tree_{args.rounds - 1}")
    rows(report, args.against, old, new, warm, args.agents)
    report.print(columns=["kernel", "against", "s_rev", "s_tree", "ratio", "same_steps", "warm_s", "warm_compiled"])
    report.write(args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
