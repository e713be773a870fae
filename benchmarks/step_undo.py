"""Cost of the step undo (World.rollback): the navigation SIMULATE phase with and without it.

The default city crowd (density of 10,000 agents per 240 m square) is
stepped 20 times, then blocks of 16 steps with the undo off and on are
interleaved (4 rounds, medians and spread). The undo copies the columns
the systems write (engine/undo.py), so its cost is memory bandwidth.

    python -m benchmarks.step_undo [--counts 100000 1000000] [--json PATH] [--quick]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.navigation import build  # noqa: E402
from benchmarks.protocol import Report, arguments, interleaved, ratio_text  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = arguments("cost of undoing a failed step")
    parser.add_argument("--counts", type=int, nargs="+", default=[100_000, 1_000_000])
    args = parser.parse_args(argv)
    if args.quick:
        args.counts = [5_000]
    report = Report("benchmarks.step_undo")
    for n in args.counts:
        world = build(n)
        for _ in range(20):
            world.step(1 / 30)

        def block(flag: bool):
            def run() -> float:
                world.rollback = flag
                start = time.perf_counter()
                for _ in range(16):
                    world.step(1 / 30)
                return (time.perf_counter() - start) * 1e3 / 16
            return run

        timings = interleaved({"off": block(False), "on": block(True)}, rounds=4)
        off, on = timings["off"], timings["on"]
        report.add(agents=n, step_ms_undo_off=off.median, spread_off_ms=off.spread, step_ms_undo_on=on.median,
                   spread_on_ms=on.spread, overhead_frac=on.median / off.median - 1, ratio=ratio_text(on, off))
        world.close()
    report.print()
    report.write(args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
