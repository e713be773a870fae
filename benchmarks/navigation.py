"""Navigation speed against collision quality, beside ORCA (RVO2 through pyrvo).

For each agent count the default city is scaled so the density stays the
same (240 m a side per 10,000 agents). Our SIMULATE phase (goals ->
heightmap avoidance -> inter-collision grid -> locomotion) is timed per
step; ORCA (``pyrvo``, optional: ``pip install -e .[bench]``) runs from the
same start positions with the same goals, steered by the same flow fields
(its preferred velocity), with the buildings as obstacles; its time is
``do_step`` alone (setting preferred velocities from Python is left out, in
ORCA's favour). Both are measured after the same number of steps:
agents inside buildings, overlapping pairs, minimum separation over the
sum of radii, stuck fraction and progress towards goals.

    python -m benchmarks.navigation [--counts 10000 100000 1000000] [--orca-max 100000] [--json PATH] [--quick]
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.protocol import Report, arguments  # noqa: E402
from engine import World  # noqa: E402
from engine.city.heightmap import Heightmap  # noqa: E402
from engine.city.model import City  # noqa: E402
from engine.city.procedural import make_city  # noqa: E402
from systems.goals import FlowField  # noqa: E402
from systems.navigation import NavigationPlugin, Walkable  # noqa: E402
from systems.navigation_metrics import CrowdMetrics, measure  # noqa: E402
from systems.navigation_settings import NavigationSettings  # noqa: E402

DT = 1 / 30


def build(n: int, seed: int = 0) -> tuple[World, NavigationPlugin]:
    size = 240.0 * math.sqrt(n / 10_000)
    big = n > 200_000
    world = World(seed=seed, capacity=n)
    plugin = NavigationPlugin(city=make_city(seed=seed, size=size), cell=1.0 if big else 0.5,
                              flow_factor=2 if big else 1)
    world.add_plugin(plugin)
    plugin.spawn(world, n)
    world.finalize()
    return world, plugin


def world_metrics(world: World, x, z, radius, speed, moved, goal, before, elapsed):
    return measure(x, z, radius, moved, goal, speed, elapsed, before, world.resource(Heightmap),
                   world.resource(Walkable).mask, world.resource(FlowField))


def run_ours(world: World, steps: int, timed: int) -> dict:
    """Metrics after ``steps`` steps, then the mean SIMULATE ms over ``timed`` more."""
    metrics = CrowdMetrics(world)
    metrics()
    for _ in range(steps):
        world.step(DT)
    result = metrics()
    per_system = {s.label(): 0.0 for s in world.active_systems}
    wall = time.perf_counter()
    for _ in range(timed):
        world.step(DT)
        for name, ms in world.timings.items():
            per_system[name] += ms / timed
    result["wall_ms"] = (time.perf_counter() - wall) * 1e3 / timed
    result["simulate_ms"] = sum(per_system.values())
    result["per_system"] = per_system
    return result


def run_orca(world: World, start: np.ndarray, goal: np.ndarray, speed: np.ndarray, radii: np.ndarray, steps: int,
             seed: int) -> dict:
    """ORCA from ``start`` (n, 2) with goals, speeds and radii (n,) as ours began, along the same flow fields."""
    import pyrvo

    field, settings = world.resource(FlowField), world.resource(NavigationSettings)
    speed = np.asarray(speed, np.float64)
    radius = float(radii.max())
    sim = pyrvo.RVOSimulator()
    sim.set_time_step(DT)
    sim.set_agent_defaults(2.0, 10, 2.0, 1.0, radius, float(speed.max()))
    for x, z in start:
        sim.add_agent((float(x), float(z)))
    city = world.resource(City)
    for ring, height in zip(city.footprints, city.heights):
        if height > settings.max_step:
            sim.add_obstacle([(float(a), float(b)) for a, b in ring])
    sim.process_obstacles()
    rng = np.random.default_rng(seed)
    goal = goal.copy()
    pos = start.astype(np.float64).copy()
    _, before = world_metrics(world, pos[:, 0], pos[:, 1], radii, speed, np.ones(len(pos)), goal, None, 0.0)
    goal0 = goal.copy()
    nz, nx = field.heading.shape[1:]
    orca_s, last = 0.0, pos.copy()
    for _ in range(steps):
        gx, gz = field.goals_xz[goal, 0], field.goals_xz[goal, 1]
        arrived = (pos[:, 0] - gx) ** 2 + (pos[:, 1] - gz) ** 2 < settings.arrival ** 2
        goal[arrived] = (goal[arrived] + 1 + rng.integers(0, field.count - 1, arrived.sum())) % field.count
        i = np.clip(((pos[:, 1] - field.z0) / field.cell).astype(int), 0, nz - 1)
        j = np.clip(((pos[:, 0] - field.x0) / field.cell).astype(int), 0, nx - 1)
        heading = field.heading[goal, i, j].astype(np.float64)
        direct = np.arctan2(field.goals_xz[goal, 0] - pos[:, 0], field.goals_xz[goal, 1] - pos[:, 1])
        heading = np.where(np.isfinite(heading), heading, direct)
        vx, vz = speed * np.sin(heading), speed * np.cos(heading)
        for a in range(len(pos)):
            sim.set_agent_pref_velocity(a, (float(vx[a]), float(vz[a])))
        t0 = time.perf_counter()
        sim.do_step()
        orca_s += time.perf_counter() - t0
        last = pos
        pos = np.array([sim.get_agent_position(a).to_tuple() for a in range(len(pos))])
    moved = np.hypot(*(pos - last).T)
    moved[moved < 1e-6] = 0.0
    before = np.where(goal == goal0, before, np.nan)
    metrics, _ = world_metrics(world, pos[:, 0], pos[:, 1], radii, speed, moved, goal, before, steps * DT)
    metrics["orca_ms"] = orca_s * 1e3 / steps
    return metrics


def row(name: str, n: int, ms: float, m: dict) -> str:
    return (f"{name:<6} {n:>9} {ms:>10.2f} {ms * 1e6 / n:>9.1f} {m['inside_buildings']:>7} "
            f"{m['overlapping_pairs']:>9} {m['min_separation']:>8.3f} {m['stuck'] / n:>7.1%} "
            f"{m['mean_progress']:>9.3f}")


def metrics_row(name: str, n: int, ms: float, m: dict) -> dict:
    return {"method": name, "agents": n, "step_ms": ms, "ns_per_agent_step": ms * 1e6 / n,
            "inside_buildings": m["inside_buildings"], "overlapping_pairs": m["overlapping_pairs"],
            "min_separation": m["min_separation"], "stuck_frac": m["stuck"] / n, "progress": m["mean_progress"]}


def main(argv: list[str] | None = None) -> int:
    parser = arguments("navigation speed and collision quality against ORCA")
    parser.add_argument("--counts", type=int, nargs="+", default=[10_000, 100_000, 1_000_000])
    parser.add_argument("--orca-max", type=int, default=100_000, help="largest count ORCA is run at")
    parser.add_argument("--steps", type=int, default=30, help="steps before the metrics (both methods)")
    args = parser.parse_args(argv)
    if args.quick:
        args.counts, args.steps = [2000], 10
    report = Report("benchmarks.navigation")
    try:
        import pyrvo  # noqa: F401
        have_orca = True
    except ImportError:
        have_orca = False
        print("pyrvo is not installed (pip install -e .[bench]): ORCA columns are left out")
    print(f"dt = {DT:.4f} s, density 10,000 agents per 240 m x 240 m city, metrics after {args.steps} steps")
    print(f"{'method':<6} {'agents':>9} {'ms/step':>10} {'ns/agent':>9} {'inside':>7} {'overlaps':>9} "
          f"{'min sep':>8} {'stuck':>7} {'progress':>9}")
    for n in args.counts:
        started = time.perf_counter()
        world, _ = build(n)
        setup = time.perf_counter() - started
        start = world.agents["position"][:, [0, 2]].astype(np.float64).copy()  # before our rows are re-sorted
        goal, speed, radii = (world.agents[c].copy() for c in ("goal", "speed", "radius"))
        ours = run_ours(world, args.steps, timed=16 * max(1, int(2e6 // n // 16)))  # whole sort periods
        report.add(**metrics_row("ours", n, ours["simulate_ms"], ours), setup_s=setup, wall_ms=ours["wall_ms"])
        print(row("ours", n, ours["simulate_ms"], ours) + f"   (setup {setup:.1f} s, wall {ours['wall_ms']:.2f} ms/step: "
              + ", ".join(f"{k} {v:.2f}" for k, v in ours["per_system"].items()) + ")")
        if have_orca and n <= args.orca_max:
            orca = run_orca(world, start, goal, speed, radii, args.steps, seed=1)
            report.add(**metrics_row("orca", n, orca["orca_ms"], orca),
                       ours_speedup=orca["orca_ms"] / ours["simulate_ms"])
            print(row("orca", n, orca["orca_ms"], orca) + f"   (ours is {orca['orca_ms'] / ours['simulate_ms']:.0f}x "
                  "faster per agent-step)")
        world.close()
    report.write(args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
