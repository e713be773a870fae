"""The rerouting of this tree against another commit's, on one captured crowd.

One batch of the Congestion system's work: the congestion factor of the
crowd's positions (``systems/congestion.py: congestion_factor``) and the
flow fields of ``--goals`` goals with that cost
(``systems/goals/kernels.py: flow_fields``, the goals in parallel, one a
thread), REV's two files against this tree's, alternately
(``--rounds`` interleaved rounds, the ratio taken within each round:
:func:`benchmarks.protocol.paired_ratio`), on the default city crowd of
``benchmarks.navigation`` walked ``--seconds`` of simulated time. Each
side gets what its own Congestion system keeps between batches (this
tree's keeps the walkable area of the density windows, a commit that
has no ``area`` argument recomputes it); the kernel is called directly,
so ``FlowField.recompute``'s input checks (a few passes over the cells,
this tree's a cost-range check more) are left out on both sides. The
error columns say whether
the factor, the distances and the headings of the two are the same bit
for bit, which an exact change must give (a side whose fields hold each
cell's move code, since the Goals system's fields became a byte a cell,
compared by the headings of its codes).

    python -m benchmarks.reroute_ab [--against REV] [--agents N] [--seconds S] [--goals K] [--rounds R]
                                    [--json PATH] [--quick]
"""

from __future__ import annotations

import inspect
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.navigation import DT, build  # noqa: E402
from benchmarks.protocol import Report, arguments, interleaved, paired_ratio  # noqa: E402
from benchmarks.revisions import module_at, module_here  # noqa: E402

FILES = ("systems/congestion.py", "systems/goals/kernels.py")


def captured_crowd(agents: int, seconds: float):
    """The default city crowd walked ``seconds``: its positions (copied), its flow field and the congestion weight."""
    from systems.goals import FlowField
    from systems.navigation_settings import NavigationSettings

    world = build(agents)
    for _ in range(round(seconds / DT)):
        world.step(DT)
    position = world.agents["position"].copy()
    field, congestion = world.resource(FlowField), world.resource(NavigationSettings).congestion
    world.close()
    return position, field, congestion


def batch_of(congestion_module, kernels_module, position, field, congestion: float, goals: np.ndarray):
    """A callable timing one batch with these modules (ms), and the dict its outputs are kept in."""
    kept = {}
    factor_of = congestion_module.congestion_factor
    area = {}
    if "area" in inspect.signature(factor_of).parameters:  # what that side's Congestion system keeps
        area["area"] = congestion_module.walkable_area(field)
    cells = field.cells[goals]
    distance = np.empty((len(goals),) + field.walkable.shape, np.float32)
    ways = getattr(kernels_module, "WAY_HEADINGS", None)  # a tree whose fields hold move codes, not float32
    heading = np.empty(distance.shape, np.float32 if ways is None else np.uint8)
    which = np.arange(len(goals), dtype=np.int64)

    def run() -> float:
        start = time.perf_counter()
        factor = factor_of(position, field, congestion, **area)
        cost = (field.cost * factor).astype(np.float32)
        kernels_module.flow_fields(field.walkable, cost, field.blocked, cells, which, field.cell, distance, heading)
        ms = (time.perf_counter() - start) * 1e3
        kept.update(factor=factor, distance=distance, heading=heading if ways is None else ways[heading])
        return ms
    return run, kept


def main(argv: list[str] | None = None) -> int:
    parser = arguments("this tree's rerouting (congestion factor and flow fields) against another commit's")
    parser.add_argument("--against", default="HEAD", metavar="REV", help="the commit to compare with (HEAD)")
    parser.add_argument("--agents", type=int, default=100_000)
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated time walked before the capture")
    parser.add_argument("--goals", type=int, default=2, help="goals in the batch (the system's reroute_batch: 2)")
    parser.add_argument("--rounds", type=int, default=7)
    args = parser.parse_args(argv)
    if args.quick:
        args.agents, args.seconds, args.rounds = 2_000, 0.5, 3
    if args.agents < 1 or not args.seconds >= 0 or args.rounds < 3 or args.goals < 1:
        parser.error("--agents and --goals must be at least 1, --seconds at least 0 and --rounds at least 3")
    theirs = [module_at(args.against, path) for path in FILES]
    ours = [module_here(path) for path in FILES]
    position, field, congestion = captured_crowd(args.agents, args.seconds)
    goals = np.arange(min(args.goals, field.count), dtype=np.int64)
    run_rev, out_rev = batch_of(*theirs, position, field, congestion, goals)
    run_tree, out_tree = batch_of(*ours, position, field, congestion, goals)
    run_rev(), run_tree()  # compile or load the kernels
    timings = interleaved({"rev": run_rev, "tree": run_tree}, rounds=args.rounds)
    ratio, low, high = paired_ratio(timings["tree"], timings["rev"])
    same = {key: bool(np.array_equal(out_rev[key], out_tree[key], equal_nan=True)) for key in out_tree}
    report = Report("benchmarks.reroute_ab")
    report.add(agents=args.agents, walked_s=args.seconds, against=args.against, goals=len(goals),
               cells=int(field.walkable.size), batch_ms_rev=timings["rev"].median,
               batch_ms_tree=timings["tree"].median, spread_rev_ms=timings["rev"].spread,
               spread_tree_ms=timings["tree"].spread, ratio_tree_over_rev=ratio, ratio_low=low, ratio_high=high,
               same_factor=same["factor"], same_distance=same["distance"], same_heading=same["heading"])
    report.print()
    report.write(args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
