"""Two navigation settings against each other on one city, their steps timed in turn in one process.

A change of behaviour (``resteer``, ``sight``, ...) changes the crowd, so
``benchmarks.steer_ab`` (both kernels on the same inputs) cannot time it,
and whole navigation runs an hour apart drift on this host by up to 2x
(``docs/report/navigation_1m_20s_register_pairs.txt``). This builds the
default city crowd of ``benchmarks.navigation`` twice, with the defaults
("base") and with the ``--set`` overrides of :class:`NavigationSettings`
and the ``--plugin`` ones of :class:`NavigationPlugin`'s numbers (the
collision grid's ``grid_cell``, ...) ("set"), walks each
``--seconds`` of simulated time (20 by default: past the start-up), then
times ``--rounds`` rounds of ``--steps`` steps of each in turn ("base"
first; :func:`benchmarks.protocol.interleaved`); the ratio within each
round cancels the drift, and its spread over the rounds is stated. Both crowds take the same
steps, so each round covers the same part of the rerouting's schedule in
both. Speed is SIMULATE's time a step (the systems' own timings) and the
inter-collision grid's part of it; quality is each crowd's stuck share
and progress over the last 2 s of its walk (:class:`CrowdMetrics`,
independent of the settings), so a faster setting shows what it costs.

    python -m benchmarks.settings_ab --set NAME=VALUE [--set ...] [--plugin NAME=VALUE ...] [--agents N]
                                     [--seconds S] [--rounds R] [--steps K] [--json PATH] [--quick]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.navigation import DT, WINDOW, build  # noqa: E402
from benchmarks.protocol import (Report, arguments, checked_crowd_rounds, crowd_rounds, interleaved,  # noqa: E402
                                 paired_ratio)
from engine.errors import InvalidValueError  # noqa: E402
from engine.threads import threads_for  # noqa: E402
from systems.inter_collision import InterCollision  # noqa: E402
from systems.navigation_metrics import CrowdMetrics  # noqa: E402
from systems.navigation import NavigationPlugin  # noqa: E402
from systems.navigation_settings import NavigationSettings  # noqa: E402


def walked(agents: int, seconds: float, settings: dict, plugin: dict | None = None):
    """The default city crowd with ``settings`` (and the navigation plugin's ``plugin`` numbers) walked
    ``seconds``, and its metrics over the last 2 s of it."""
    world = build(agents, settings=settings, plugin=plugin)
    metrics, steps = CrowdMetrics(world), round(seconds / DT)
    for k in range(steps):
        if k == max(steps - round(WINDOW / DT), 0):
            metrics.mark()
        world.step(DT)
    return world, metrics()


def main(argv: list[str] | None = None) -> int:
    parser = arguments("two navigation settings against each other on one city, steps timed in turn")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", dest="overrides",
                        help="a NavigationSettings override of the 'set' crowd (repeatable; 'base' keeps the "
                             "defaults)")
    parser.add_argument("--plugin", action="append", default=[], metavar="NAME=VALUE", dest="plugin",
                        help="a NavigationPlugin number of the 'set' crowd (grid_cell, wall_cost, ...; repeatable)")
    crowd_rounds(parser, agents=100_000, rounds=15, steps=16,
                 steps_help="steps of each crowd a round (16: a spatial sort's period)")
    args = parser.parse_args(argv)
    checked_crowd_rounds(parser, args, quick=(2_000, 2.5, 3, 4))
    if not args.overrides and not args.plugin:
        parser.error("give at least one --set or --plugin NAME=VALUE (what to compare with the defaults)")
    try:
        overrides = NavigationSettings.overrides(args.overrides)
        plugin = NavigationPlugin.overrides(args.plugin)
    except InvalidValueError as error:
        parser.error(str(error))
    report = Report("benchmarks.settings_ab")
    try:
        crowds = {name: walked(args.agents, args.seconds, *options)
                  for name, options in (("base", ({}, {})), ("set", (overrides, plugin)))}
    except InvalidValueError as error:  # a crowd too small for the smallest default city, a setting's own check
        parser.error(str(error))
    grid = InterCollision.label()
    spent = {name: {"grid": 0.0, "steps": 0} for name in crowds}

    def variant(name: str):
        world = crowds[name][0]

        def run() -> float:
            total = 0.0
            for _ in range(args.steps):
                world.step(DT)
                total += sum(world.timings.values())
                spent[name]["grid"] += world.timings[grid]
            spent[name]["steps"] += args.steps
            return total / args.steps
        return run

    timings = interleaved({name: variant(name) for name in crowds}, rounds=args.rounds)
    ratio, low, high = paired_ratio(timings["set"], timings["base"])
    for name, (world, quality) in crowds.items():
        report.add(crowd=name, settings=" ".join(args.overrides + args.plugin) if name == "set" else "defaults",
                   agents=args.agents, walked_s=args.seconds,
                   threads=threads_for(args.agents, world.parallel_from),
                   simulate_ms=timings[name].median, spread_ms=timings[name].spread,
                   grid_ms=spent[name]["grid"] / spent[name]["steps"],
                   ratio_set_over_base=ratio if name == "set" else 1.0,
                   ratio_low=low if name == "set" else 1.0, ratio_high=high if name == "set" else 1.0,
                   stuck_pct=100.0 * quality["stuck"] / args.agents, progress=quality["mean_progress"])
    report.print()
    report.write(args.json)
    for world, _ in crowds.values():
        world.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
