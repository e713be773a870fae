"""Engine overhead per step: 10 trivial systems against a bare numpy loop.

Each of the 10 systems adds ``dt`` to its own float32 column; the baseline
does the same 10 in-place adds on the same arrays in a plain Python loop, so
memory traffic is identical and only the engine differs. Both are timed in
the same run, interleaved, best of several batches. The engine is timed
without the step undo (``World(rollback=False)``) and with it (the default:
every written column is copied once per step, so for these systems, which
write everything and do nothing else, it costs about one more pass over
the data per system). Printed per agent count:
ms per step for both, the ratio, the overhead per system per step measured
two ways (engine minus bare; step wall time minus the systems' own run
time), the bare loop's own run-to-run spread as a noise floor, and whether
every column holds exactly the float32 sum of its adds. The engine's own
cost is the "(step - runs)" column; at 1M agents "engine minus bare" is
within the memory-bandwidth noise that the bare-vs-bare column shows.

    python -m benchmarks.engine_overhead [--counts 10000 100000 1000000] [--json PATH] [--quick]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.protocol import Report, arguments  # noqa: E402
from components import Column  # noqa: E402
from engine import Phase, System, World  # noqa: E402

N_SYSTEMS = 10


def make_adder(i: int) -> type[System]:
    name = f"c{i}"

    def run(self, dt):
        self.world.agents[name] += np.float32(dt)

    return type(f"Add{i}", (System,), {"phase": Phase.SIMULATE, "reads": (name,), "writes": (name,), "run": run})


def build_world(n: int) -> World:
    world = World(seed=0, capacity=n, rollback=False, columns=[Column(f"c{i}", np.float32, (), 0.0, "counter, s") for i in range(N_SYSTEMS)])
    for i in range(N_SYSTEMS):
        world.add_system(make_adder(i)())
    world.spawn(n)
    world.finalize()
    return world


def time_engine(world: World, steps: int, rollback: bool = False) -> tuple[float, float]:
    """Seconds per step, and seconds per step spent inside the systems' run()."""
    world.rollback = rollback
    inside = 0.0
    start = time.perf_counter()
    for _ in range(steps):
        world.step(1e-3)
        inside += sum(world.timings.values())
    return (time.perf_counter() - start) / steps, inside * 1e-3 / steps


def time_bare(columns: list[np.ndarray], steps: int) -> float:
    dt = np.float32(1e-3)
    start = time.perf_counter()
    for _ in range(steps):
        for col in columns:
            col += dt
    return (time.perf_counter() - start) / steps


def measure(n: int, repeats: int) -> dict[str, float]:
    """Best-of-``repeats`` timings at ``n`` agents; the bare loop works on the same arrays."""
    steps = max(50, int(2e8 // max(n, 1) // N_SYSTEMS))
    world = build_world(n)
    bare = [world.agents[f"c{i}"] for i in range(N_SYSTEMS)]  # same memory: only the engine differs
    best_engine, best_inside, best_bare, best_again, best_undo = np.inf, np.inf, np.inf, np.inf, np.inf
    adds = 0
    for _ in range(repeats):
        engine_s, inside_s = time_engine(world, steps)
        bare_s = time_bare(bare, steps)
        best_again = min(best_again, time_bare(bare, steps))
        best_undo = min(best_undo, time_engine(world, steps, rollback=True)[0])
        adds += 4 * steps
        if engine_s < best_engine:
            best_engine, best_inside = engine_s, inside_s
        best_bare = min(best_bare, bare_s)
    expected = np.float32(0)
    for _ in range(adds):
        expected += np.float32(1e-3)
    exact = all(bool((world.agents[f"c{i}"] == expected).all()) for i in range(N_SYSTEMS))
    world.close()
    return {
        "n": n,
        "steps": steps,
        "engine_ms": best_engine * 1e3,
        "bare_ms": best_bare * 1e3,
        "vs_bare_us": (best_engine - best_bare) * 1e6 / N_SYSTEMS,
        "outside_run_us": (best_engine - best_inside) * 1e6 / N_SYSTEMS,
        "noise_us": abs(best_again - best_bare) * 1e6 / N_SYSTEMS,
        "undo_ms": best_undo * 1e3,
        "undo_per_system_us": (best_undo - best_engine) * 1e6 / N_SYSTEMS,
        "exact": exact,
    }


def main(argv: list[str] | None = None) -> int:
    parser = arguments("engine overhead per step with 10 trivial systems")
    parser.add_argument("--counts", type=int, nargs="+", default=[10_000, 100_000, 1_000_000])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    if args.quick:
        args.counts, args.repeats = [10_000], 3
    report = Report("benchmarks.engine_overhead")
    print(f"{N_SYSTEMS} trivial systems (one float32 add each) vs a bare numpy loop, best of {args.repeats} batches")
    for n in args.counts:
        r = measure(n, args.repeats)
        report.add(agents=r["n"], steps=r["steps"], engine_ms=r["engine_ms"], bare_ms=r["bare_ms"],
                   ratio=r["engine_ms"] / r["bare_ms"], overhead_per_system_us=r["vs_bare_us"],
                   step_minus_runs_per_system_us=r["outside_run_us"], bare_noise_us=r["noise_us"],
                   engine_with_undo_ms=r["undo_ms"], undo_per_system_us=r["undo_per_system_us"],
                   state_exact=r["exact"])
    report.print()
    report.write(args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
