"""The steering kernel (or the cell list's sort) of this tree against the same file at another commit, on one
captured crowd.

Speed work on ``systems/inter_collision/kernels.py: steer`` needs A/B
timings finer than this host's drift between runs (the same 100,000-agent
navigation run has taken 155 and 257 ms a step within a quarter of an
hour: ``docs/report/navigation_free_time_ab.txt``). This builds the
default city crowd of ``benchmarks.navigation``, walks it ``--seconds``
of simulated time (20 by default: past the start-up), captures the
inputs of the next steering call, and calls REV's kernel and this
tree's alternately on copies of them (``--rounds`` rounds,
:func:`benchmarks.protocol.interleaved`); the ratio taken within each
round cancels the drift. Only the kernels file is
taken from REV (its imports resolve in this tree). Arguments are passed
by name, so a kernel with fewer of them (an older signature) gets its
own; one that needs an argument this tree's does not have cannot be
compared (an error says which: kernels before the cell list, the walls,
the goal field and the rules became named tuples took them one by one). The error columns compare the two
kernels' outputs on the same inputs: the largest difference in the steps
(m) and whether steps and kept looks are the same bit for bit, which an
exact change must give. ``--kernel register`` times the cell list's sort
(``register``) instead, on the same crowd's positions, and compares its
keys, starts and order. REV's copy is compiled once into a cache under
the system's temporary directory, keyed by the file's git blob; when the
file is the same as this tree's, this tree's kernel runs for both (a
check of the harness: the same output, a ratio of about 1).

    python -m benchmarks.steer_ab [--against REV] [--kernel steer|register] [--agents N] [--seconds S] [--rounds R]
                                  [--json PATH] [--quick]
"""

from __future__ import annotations

import inspect
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks.navigation import DT, build  # noqa: E402
from benchmarks.protocol import Report, arguments, interleaved, paired_ratio  # noqa: E402
from benchmarks.revisions import module_at  # noqa: E402

KERNELS = "systems/inter_collision/kernels.py"
WRITES = {"steer": ("step", "steering"), "register": ("keys", "cells")}  # fresh copies for every call
WRITTEN = WRITES["steer"]


def fresh(value):
    """A copy of an array, or of a named tuple's arrays (the cell list's order and starts), else ``value``."""
    if isinstance(value, np.ndarray):
        return value.copy()
    if isinstance(value, tuple) and hasattr(value, "_fields"):
        return type(value)(*(fresh(field) for field in value))
    return value


def same(a, b) -> bool:
    """Whether two outputs (arrays, or named tuples of them) are equal bit for bit."""
    if isinstance(a, tuple):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    return bool(np.array_equal(a, b)) if isinstance(a, np.ndarray) else a == b


def kernel_at(rev: str, name: str = "steer"):
    """REV's kernel ``name`` (:func:`benchmarks.revisions.module_at`: this tree's own when the file is the same)."""
    return getattr(module_at(rev, KERNELS), name)


def captured_inputs(agents: int, seconds: float) -> tuple[dict, int]:
    """The default city crowd walked ``seconds``: the next steering call's inputs by name (arrays copied), and
    the numba thread count."""
    import numba

    import systems.inter_collision.system as inter_collision

    world = build(agents)
    for _ in range(round(seconds / DT)):
        world.step(DT)
    real, captured = inter_collision.steer, {}

    def capture(*args):
        captured["args"] = tuple(fresh(a) for a in args)
        return real(*args)

    inter_collision.steer = capture
    try:
        world.step(DT)
    finally:
        inter_collision.steer = real
    world.close()
    names = list(inspect.signature(real.py_func).parameters)
    return dict(zip(names, captured["args"], strict=True)), numba.get_num_threads()


def compare(inputs: dict, kernels: dict, rounds: int,
            written: tuple[str, ...] = WRITTEN) -> tuple[dict, dict[str, dict[str, np.ndarray]]]:
    """Each kernel called (by name) on ``inputs``, once to compile or load, then interleaved ``rounds`` times,
    every call on fresh copies of the arrays it writes (``written``): the timings (ms) and each one's last
    outputs. ``inputs`` is left as it was."""
    outputs: dict[str, dict[str, np.ndarray]] = {}

    def variant(name: str, kernel):
        names = list(inspect.signature(getattr(kernel, "py_func", kernel)).parameters)

        def run() -> float:
            call = {key: inputs[key] for key in names}
            for key in written:
                call[key] = fresh(inputs[key])
            start = time.perf_counter()
            kernel(**call)
            ms = (time.perf_counter() - start) * 1e3
            outputs[name] = {key: call[key] for key in written}
            return ms
        return run

    runs = {name: variant(name, kernel) for name, kernel in kernels.items()}
    for run in runs.values():
        run()
    return interleaved(runs, rounds=rounds), outputs


def main(argv: list[str] | None = None) -> int:
    parser = arguments("this tree's steering kernel (or cell list sort) against another commit's, on one captured "
                       "crowd")
    parser.add_argument("--against", default="HEAD", metavar="REV", help="the commit to compare with (HEAD)")
    parser.add_argument("--kernel", choices=sorted(WRITES), default="steer",
                        help="steer (the default) or register (the cell list's sort of the same crowd)")
    parser.add_argument("--agents", type=int, default=100_000)
    parser.add_argument("--seconds", type=float, default=20.0,
                        help="simulated time walked before the capture (20: past the start-up, the navigation "
                             "benchmark's first checkpoint after it)")
    parser.add_argument("--rounds", type=int, default=15)
    args = parser.parse_args(argv)
    if args.quick:
        args.agents, args.seconds, args.rounds = 2_000, 0.5, 3
    if args.agents < 1 or not args.seconds >= 0 or args.rounds < 3:
        parser.error("--agents must be at least 1, --seconds at least 0 and --rounds at least 3")
    from systems.inter_collision import kernels

    ours, theirs = getattr(kernels, args.kernel), kernel_at(args.against, args.kernel)
    inputs, threads = captured_inputs(args.agents, args.seconds)
    inputs["keys"] = np.empty_like(inputs["cells"].order)  # register's scratch (steer takes none)
    wanted = list(inspect.signature(getattr(theirs, "py_func", theirs)).parameters)
    missing = [name for name in wanted if name not in inputs]
    if missing:
        raise SystemExit(f"steer_ab: the {args.kernel} at {args.against} needs {', '.join(missing)}, which this "
                         "captured steering call does not have")
    written = WRITES[args.kernel]
    timings, outputs = compare(inputs, {"rev": theirs, "tree": ours}, args.rounds, written)
    ratio, low, high = paired_ratio(timings["tree"], timings["rev"])
    identical = all(same(outputs["rev"][key], outputs["tree"][key]) for key in written)
    differs = {}
    if args.kernel == "steer":
        step_rev = outputs["rev"]["step"].astype(np.float64)
        step_tree = outputs["tree"]["step"].astype(np.float64)
        differs["max_step_diff_m"] = float(np.max(np.abs(step_tree - step_rev))) if step_rev.size else 0.0
    report = Report("benchmarks.steer_ab")
    report.add(kernel=args.kernel, agents=args.agents, walked_s=args.seconds, against=args.against,
               threads=threads, ms_rev=timings["rev"].median, ms_tree=timings["tree"].median,
               spread_rev_ms=timings["rev"].spread, spread_tree_ms=timings["tree"].spread,
               ratio_tree_over_rev=ratio, ratio_low=low, ratio_high=high, **differs, identical=identical)
    report.print()
    report.write(args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
