"""City demo entry point.

Until the city, the impostor renderer and the window exist, this runs the
headless part of the demo: a crowd of random walkers stepped for
``--steps`` steps, then a per-system timing table. Extra systems come in
with ``--plugin module:Name``.

    python game/city_demo.py --agents 10000 --steps 200
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from engine import World, format_timings, load_plugin  # noqa: E402
from systems.random_walk import RandomWalkPlugin  # noqa: E402


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, default=10_000, help="number of agents (default 10000)")
    parser.add_argument("--steps", type=int, default=200, help="simulation steps to run (default 200)")
    parser.add_argument("--dt", type=float, default=1 / 30, help="step in seconds (default 1/30)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--plugin", action="append", default=[], metavar="module:Name", help="add a user plugin")
    args = parser.parse_args(argv)
    if args.agents < 0 or args.steps < 0:
        parser.error("--agents and --steps must be >= 0")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    walkers = RandomWalkPlugin()
    with World(seed=args.seed, capacity=max(args.agents, 1)) as world:
        world.add_plugin(walkers)
        for spec in args.plugin:
            world.add_plugin(load_plugin(spec))
        walkers.spawn(world, args.agents)
        world.finalize()
        start = time.perf_counter()
        for _ in range(args.steps):
            world.step(args.dt)
        elapsed = time.perf_counter() - start
        print(f"{args.agents} agents, {args.steps} steps of {args.dt:.4f} s in {elapsed:.2f} s "
              f"({1e3 * elapsed / max(args.steps, 1):.3f} ms per step)")
        print(format_timings(world))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
