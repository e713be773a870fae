"""One thread against all of numba's for small crowds: from how many agents a step pays for waking the others.

For each of ``--counts`` this builds the default city crowd of
``benchmarks.navigation`` (``World(parallel_from=0)``, so the world
itself never switches), walks it ``--seconds`` (20: past the start-up), then times ``--rounds`` rounds of
``--steps`` steps on one thread and on all of numba's threads
(:func:`numba.set_num_threads`; one thread first in every round,
:func:`benchmarks.protocol.interleaved`), SIMULATE's time a step by the
systems' own timings. The ratio (all threads over one) within each round
cancels the host's drift; :data:`engine.threads.PARALLEL_FROM`, below
which a world steps on one thread, comes from where it falls under 1. A
crowd steps bit for bit the same on any number of threads, so only the
speed differs.

    python -m benchmarks.threads [--counts 1000 3000 4000 5000 7000 10000 20000] [--rounds 30] [--steps 20]
                                 [--seconds 20] [--json PATH] [--quick]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numba

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.navigation import DT, build  # noqa: E402
from benchmarks.protocol import Report, arguments, interleaved, paired_ratio  # noqa: E402
from engine.threads import PARALLEL_FROM, threads_for  # noqa: E402


def compare(n: int, rounds: int, steps: int, seconds: float = 20.0) -> dict:
    """The default city crowd of ``n`` walked ``seconds``, then stepped on one thread and on all in turn: the row."""
    threads = numba.get_num_threads()
    world = build(n, parallel_from=0)
    for _ in range(round(seconds / DT)):
        world.step(DT)

    def on(k: int):
        def run() -> float:
            numba.set_num_threads(k)
            try:
                total = 0.0
                for _ in range(steps):
                    world.step(DT)
                    total += sum(world.timings.values())
            finally:
                numba.set_num_threads(threads)
            return total / steps
        return run

    timings = interleaved({"one": on(1), "all": on(threads)}, rounds=rounds)
    world.close()
    ratio, low, high = paired_ratio(timings["all"], timings["one"])
    return {"agents": n, "threads": threads, "one_thread_ms": timings["one"].median,
            "all_threads_ms": timings["all"].median, "ratio_all_over_one": ratio, "ratio_low": low,
            "ratio_high": high, "world_steps_on": threads_for(n, PARALLEL_FROM)}


def main(argv: list[str] | None = None) -> int:
    parser = arguments("one thread against all of numba's for small crowds")
    parser.add_argument("--counts", type=int, nargs="+", default=[1000, 3000, 4000, 5000, 7000, 10000, 20000])
    parser.add_argument("--rounds", type=int, default=30)
    parser.add_argument("--steps", type=int, default=20, help="steps on each thread count a round")
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated time walked before the timing")
    args = parser.parse_args(argv)
    if args.quick:
        args.counts, args.rounds, args.steps, args.seconds = [1000], 3, 2, 1.0
    if min(args.counts) < 1000 or args.rounds < 3 or args.steps < 1 or not args.seconds >= 0:
        parser.error("--counts must be at least 1000 (the smallest default city), --rounds at least 3, "
                     "--steps at least 1 and --seconds at least 0")
    report = Report("benchmarks.threads")
    for n in args.counts:
        report.add(**compare(n, args.rounds, args.steps, args.seconds), walked_s=args.seconds)
    report.print()
    print(f"World(parallel_from={PARALLEL_FROM}): fewer agents step on one thread")
    report.write(args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
