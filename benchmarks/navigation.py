"""Long-run navigation quality and speed, ours beside ORCA (RVO2 through pyrvo).

For each agent count the default city is scaled so the density stays the
same (240 m a side per 10,000 agents), agents of radius 0.3 m, speeds
N(1.3, 0.15) m/s, 8 goals, dt 1/30 s. Our SIMULATE phase (congestion ->
goals -> wall avoidance -> inter-collision grid -> locomotion) runs to each checkpoint
(default 1, 20, 60, 100 s of simulated time); ORCA (``pyrvo``, optional:
``pip install -e .[bench]``; neighbour distance 2 m, 10 neighbours, time
horizons 2 s / 1 s) starts from the same positions with the same goals,
the same per-agent arrival distances and the same flow fields for its
preferred velocity (rerouted round its own crowd on our schedule,
:mod:`systems.congestion`), the footprints taller than a step and the map's edges
as obstacles. JuPedSim's collision-free speed model (``jupedsim``, optional,
up to ``--jupedsim-max`` agents; radius 0.3 m, time gap 1 s, dt
``--jupedsim-dt``) walks the map less those footprints towards the same
goals by its own routing (not rerouted round crowds), with the same arrival
rule; its time per step is per 1/30 s of simulated time at any
``--jupedsim-dt``. Metrics (:mod:`systems.navigation_metrics`, independent
of either simulator's own geometry): centres inside the exact footprint
polygons, discs more than 2 cm past a wall, overlapping pairs, minimum
separation over the sum of radii, stuck (moved less than 10% of the
preferred distance over the last 2 s) and progress (walking distance
gained over the last 2 s over the distance walkable). After the last
checkpoint, our SIMULATE time per step is the mean over a further run of
steps (steady state, whole spatial-sort and rerouting periods), with the thread count
stated; ORCA's is its ``do_step`` alone over the whole run, on one thread,
JuPedSim's its ``iterate`` alone, with the cores it kept busy (CPU over wall time).

    python -m benchmarks.navigation [--counts 10000 100000] [--seconds 1 20 60 100] [--orca-max 10000]
                                    [--jupedsim-max 10000] [--jupedsim-dt 0.01] [--json PATH]
                                    [--set NAME=VALUE ...] [--quick]
    python -m benchmarks.navigation --contention    # 5,000 agents alone and beside a busy-loop process
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.baselines import JuPedSim, Orca, available  # noqa: E402
from benchmarks.protocol import Report, arguments  # noqa: E402
from engine import World  # noqa: E402
from engine.city.heightmap import Heightmap  # noqa: E402
from engine.city.model import City  # noqa: E402
from engine.city.procedural import make_city  # noqa: E402
from engine.errors import InvalidValueError  # noqa: E402
from engine.threads import PARALLEL_FROM, threads_for  # noqa: E402
from systems.congestion import Rerouting  # noqa: E402
from systems.goals import FlowField  # noqa: E402
from systems.goals.reference import arrival_distances  # noqa: E402
from systems.navigation import NavigationPlugin  # noqa: E402
from systems.navigation_metrics import CrowdMetrics, CrowdState  # noqa: E402
from systems.navigation_settings import NavigationSettings  # noqa: E402

DT = 1 / 30
WINDOW = 2.0  # s: stuck and progress are measured over the last WINDOW seconds before a checkpoint


def build(n: int, seed: int = 0, settings: dict | None = None, parallel_from: int = PARALLEL_FROM,
          plugin: dict | None = None) -> World:
    """The default city scaled to ``n`` agents at the benchmark's density, spawned; ``settings``: overrides of
    :class:`NavigationSettings`; ``parallel_from``: the world's (:mod:`engine.threads`); ``plugin``: overrides of
    :class:`NavigationPlugin`'s numbers (``grid_cell``, ...)."""
    size = 240.0 * math.sqrt(n / 10_000)
    big = n > 200_000
    world = World(seed=seed, capacity=n, parallel_from=parallel_from)
    options = {"cell": 1.0 if big else 0.5, "flow_factor": 2 if big else 1, **(plugin or {})}
    navigation = NavigationPlugin(city=make_city(seed=seed, size=size),
                                  settings=NavigationSettings(**(settings or {})), **options)
    world.add_plugin(navigation)
    navigation.spawn(world, n)
    world.finalize()
    return world


def timed_steps(world: World, n: int) -> int:
    """Steps the speed is averaged over: whole periods of the spatial sort (16 steps) and of the rerouting (every
    goal's field once), and at least about 2M agent-steps."""
    period = math.lcm(16, max(1, round(world.resource(NavigationSettings).reroute / DT)))
    return period * max(1, math.ceil(2e6 / n / period))


def checkpoints(seconds: list[float], dt: float = DT) -> list[tuple[int, int]]:
    """(mark step, measure step) of each checkpoint at steps of ``dt``: the window's start and its end."""
    out = []
    for t in seconds:
        end = round(t / dt)
        out.append((max(end - round(WINDOW / dt), 0), end))
    return out


def run_ours(world: World, seconds: list[float], timed: int) -> tuple[list[dict], dict]:
    """Metrics at each checkpoint, then the mean SIMULATE ms over ``timed`` more steps, by system and by the
    timed parts of systems (:attr:`engine.system.System.parts`, as ``System.part``), and the median, the 99th
    percentile and the slowest of those steps (one in 30 reroutes a batch of goals at once, unless the
    rerouting is spread: a real-time frame's worst case; the slowest alone may be the host's)."""
    metrics, rows, k = CrowdMetrics(world), [], 0
    for mark, end in checkpoints(seconds):
        while k < end:
            if k == mark:
                metrics.mark()
            world.step(DT)
            k += 1
        rows.append({"t_s": k * DT, **metrics()})
    per_system = {s.label(): 0.0 for s in world.active_systems}
    parts: dict[str, float] = {}
    steps = np.zeros(timed)
    wall = time.perf_counter()
    for t in range(timed):
        world.step(DT)
        for name, ms in world.timings.items():
            per_system[name] += ms / timed
            steps[t] += ms
        for system in world.active_systems:
            for part, ms in system.parts.items():
                key = f"{system.label()}.{part}"
                parts[key] = parts.get(key, 0.0) + ms / timed
    return rows, {"wall_ms": (time.perf_counter() - wall) * 1e3 / timed, "simulate_ms": sum(per_system.values()),
                  "median_step_ms": float(np.median(steps)), "p99_step_ms": float(np.percentile(steps, 99)),
                  "worst_step_ms": float(steps.max()),
                  "per_system": per_system, "parts": parts}


def tall_footprints(world: World) -> list[np.ndarray]:
    """The city's footprint rings taller than a step: the walls the baselines walk round."""
    city, step = world.resource(City), world.resource(NavigationSettings).max_step
    return [ring for ring, h in zip(city.footprints, city.heights) if h > step]


def orca_walls(world: World) -> list[np.ndarray]:
    """The footprints taller than a step, and four thin slabs just outside the map's edges."""
    hm = world.resource(Heightmap)
    walls = tall_footprints(world)
    x0, z0 = hm.x0, hm.z0
    x1, z1 = x0 + hm.shape[1] * hm.cell, z0 + hm.shape[0] * hm.cell
    t = 1.0
    for a, b, c, d in ((x0 - t, z0 - t, x1 + t, z0), (x0 - t, z1, x1 + t, z1 + t), (x0 - t, z0, x0, z1),
                       (x1, z0, x1 + t, z1)):
        walls.append(np.array([(a, b), (c, b), (c, d), (a, d)]))
    return walls


def next_goals(ids: np.ndarray, goal: np.ndarray, xz: np.ndarray, field: FlowField, settings: NavigationSettings,
               rng: np.random.Generator) -> np.ndarray:
    """Our arrival rule for a baseline: agents within their own arrival distance of their goal draw another goal
    (``goal`` is changed in place); returns the rows that arrived."""
    distance = arrival_distances(ids, goal, settings.arrival, settings.arrival_spread)
    gx, gz = field.goals_xz[goal, 0], field.goals_xz[goal, 1]
    arrived = (xz[:, 0] - gx) ** 2 + (xz[:, 1] - gz) ** 2 < distance ** 2
    goal[arrived] = (goal[arrived] + 1 + rng.integers(0, field.count - 1, arrived.sum())) % field.count
    return np.flatnonzero(arrived)


def walkable_area(world: World):
    """The map's rectangle less the footprints taller than a step (shapely), as JuPedSim walks it: its largest
    connected part."""
    import shapely

    hm = world.resource(Heightmap)
    box = shapely.box(hm.x0, hm.z0, hm.x0 + hm.shape[1] * hm.cell, hm.z0 + hm.shape[0] * hm.cell)
    blocks = shapely.union_all([shapely.Polygon(ring) for ring in tall_footprints(world)])
    free = box.difference(blocks)
    if free.geom_type == "MultiPolygon":
        free = max(free.geoms, key=lambda g: g.area)
    return free


def run_jupedsim(world: World, start: CrowdState, seconds: list[float], seed: int,
                 dt: float = DT) -> tuple[list[dict], float, float]:
    """JuPedSim's collision-free speed model from ``start`` at steps of ``dt``, towards the same goals by its own
    routing (shortest paths on its navigation mesh of :func:`walkable_area`, not rerouted round crowds), with our
    arrival rule (a waypoint journey per goal, switched when an agent arrives); metrics at each checkpoint, ms per
    our step of simulated time (``iterate`` alone, times the iterations in one) and the cores it kept busy.

    Agents outside the area's largest part are left out (none in the default city)."""
    import shapely

    field, settings = world.resource(FlowField), world.resource(NavigationSettings)
    area = walkable_area(world)
    keep = shapely.contains_xy(area, start.xz[:, 0], start.xz[:, 1])
    radius = float(np.max(start.radius))
    sim = JuPedSim(dt, area, radius)
    journeys = [sim.journey([tuple(field.goals_xz[g])], distance=0.5) for g in range(field.count)]
    rows, goal, speed = np.flatnonzero(keep), start.goal.copy()[keep], start.speed[keep]
    ids = start.ids[rows]
    handles = np.empty(len(rows), np.int64)
    for g in range(field.count):
        mine = np.flatnonzero(goal == g)
        handles[mine] = sim.add(start.xz[rows[mine]], speed[mine], journeys[g])
    place = np.empty(int(handles.max()) + 1 if len(handles) else 0, np.int64)
    place[handles] = np.arange(len(handles))
    metrics, rng = CrowdMetrics(world), np.random.default_rng(seed)
    radii = np.full(len(rows), radius)

    def state(k: int) -> CrowdState:
        got, xz = sim.positions()
        pos = np.empty((len(rows), 2))
        pos[place[got]] = xz
        return CrowdState(ids, pos, goal.copy(), radii, speed, k * dt)

    out, k = [], 0
    for mark, end in checkpoints(seconds, dt):
        while k < end:
            now = state(k)
            if k == mark:
                metrics.mark(now)
            for r in next_goals(ids, goal, now.xz, field, settings, rng):
                sim.sim.switch_agent_journey(int(handles[r]), *journeys[goal[r]])
            sim.step()
            k += 1
        out.append({"t_s": k * dt, **metrics(state(k))})
    return out, sim.step_ms * DT / dt, sim.cores


def run_orca(world: World, start: CrowdState, seconds: list[float], seed: int) -> tuple[list[dict], float]:
    """ORCA from ``start`` along our flow fields with our goal rule and our rerouting round crowds (from ORCA's
    own crowd, on the same schedule); metrics at each checkpoint, and ms per step (``do_step`` alone)."""
    field, settings = world.resource(FlowField), world.resource(NavigationSettings)
    orca = Orca(DT, start.xz, start.radius, start.speed * 1.0, orca_walls(world))
    metrics = CrowdMetrics(world)
    rng = np.random.default_rng(seed)
    goal, pos, speed = start.goal.copy(), start.xz.copy(), start.speed
    nz, nx = field.way.shape[1:]
    field.recompute(np.arange(field.count))  # the static fields we started from, then rerouted as ours are
    rerouting = Rerouting()  # ours: its schedule, and its batches spread or not as our settings say
    position3 = np.zeros((len(pos), 3), np.float32)
    rows, k = [], 0
    for mark, end in checkpoints(seconds):
        while k < end:
            if k == mark:
                metrics.mark(CrowdState(start.ids, pos, goal.copy(), start.radius, speed, k * DT))
            if settings.congestion > 0:
                position3[:, 0], position3[:, 2] = pos[:, 0], pos[:, 1]
                rerouting.step(field, settings, position3, DT)
            next_goals(start.ids, goal, pos, field, settings, rng)
            i = np.clip(((pos[:, 1] - field.z0) / field.cell).astype(int), 0, nz - 1)
            j = np.clip(((pos[:, 0] - field.x0) / field.cell).astype(int), 0, nx - 1)
            heading = field.heading_at(goal, i, j).astype(np.float64)
            direct = np.arctan2(field.goals_xz[goal, 0] - pos[:, 0], field.goals_xz[goal, 1] - pos[:, 1])
            heading = np.where(np.isfinite(heading), heading, direct)
            pos = orca.step(np.stack([speed * np.sin(heading), speed * np.cos(heading)], axis=1))
            k += 1
        rows.append({"t_s": k * DT, **metrics(CrowdState(start.ids, pos, goal.copy(), start.radius, speed, k * DT))})
    return rows, orca.step_ms


def contention(n: int = 5000, steps: int = 90) -> dict:
    """Median SIMULATE ms per step at ``n`` agents after 2 s, alone and beside a busy-loop process, on all of
    numba's threads (``parallel_from`` 0: a world this small would step on one, and the parallel kernels are what
    a busy neighbour could collapse)."""
    import subprocess

    world = build(n, parallel_from=0)
    for _ in range(60):
        world.step(DT)

    def median_ms() -> float:
        ms = []
        for _ in range(steps):
            world.step(DT)
            ms.append(sum(world.timings.values()))
        return float(np.median(ms))

    alone = median_ms()
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        time.sleep(0.5)
        shared = median_ms()
    finally:
        busy.kill()
        busy.wait()
    world.close()
    return {"agents": n, "alone_ms": alone, "busy_neighbour_ms": shared, "slowdown": shared / alone}


def row(name: str, n: int, ms: float, m: dict) -> str:
    return (f"{name:<6} {n:>9} {m['t_s']:>6.0f} {ms:>10.2f} {ms * 1e6 / n:>9.1f} {m['inside_buildings']:>7} "
            f"{m['wall_crossings']:>6} {m['overlapping_pairs']:>9} {m['min_separation']:>8.3f} "
            f"{m['stuck'] / n:>7.2%} {m['mean_progress']:>9.3f}")


def metrics_row(name: str, n: int, ms: float, m: dict) -> dict:
    return {"method": name, "agents": n, "t_s": m["t_s"], "step_ms": ms, "ns_per_agent_step": ms * 1e6 / n,
            "inside_buildings": m["inside_buildings"], "wall_crossings": m["wall_crossings"],
            "overlapping_pairs": m["overlapping_pairs"], "min_separation": m["min_separation"],
            "stuck_frac": m["stuck"] / n, "progress": m["mean_progress"]}


def main(argv: list[str] | None = None) -> int:
    parser = arguments("long-run navigation quality and speed against ORCA")
    parser.add_argument("--counts", type=int, nargs="+", default=[10_000, 100_000])
    parser.add_argument("--seconds", type=float, nargs="+", default=[1.0, 20.0, 60.0, 100.0],
                        help="checkpoints, s of simulated time")
    parser.add_argument("--orca-max", type=int, default=10_000,
                        help="largest count ORCA is run at (100,000 takes it about 40 minutes)")
    parser.add_argument("--jupedsim-max", type=int, default=10_000, help="largest count JuPedSim is run at")
    parser.add_argument("--jupedsim-dt", type=float, default=DT,
                        help="JuPedSim's time step, s (default ours; its own default is 0.01)")
    parser.add_argument("--contention", action="store_true",
                        help="only time 5,000 agents alone and beside a busy-loop process")
    parser.add_argument("--seed", type=int, default=0,
                        help="the city's and the crowd's seed (ORCA's and JuPedSim's tie-breaking use seed + 1)")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        help="override one of our NavigationSettings, for ours and for ORCA's goals and rerouting "
                             "(experiments; printed with the results)")
    parser.add_argument("--plugin", action="append", default=[], metavar="NAME=VALUE",
                        help="override one of our NavigationPlugin's numbers (grid_cell, ...; printed likewise)")
    args = parser.parse_args(argv)
    try:
        overrides = NavigationSettings.overrides(args.set)
        plugin = NavigationPlugin.overrides(args.plugin)
    except InvalidValueError as error:
        parser.error(str(error))
    if not (math.isfinite(args.jupedsim_dt) and 0 < args.jupedsim_dt <= 0.25):
        parser.error(f"--jupedsim-dt must be in (0, 0.25] s, got {args.jupedsim_dt}")
    if args.contention:
        import os

        m = contention()
        print(f"{m['agents']} agents on {numba.get_num_threads()} thread(s), OMP_WAIT_POLICY="
              f"{os.environ.get('OMP_WAIT_POLICY')}: {m['alone_ms']:.2f} ms/step alone, "
              f"{m['busy_neighbour_ms']:.2f} ms beside a busy loop ({m['slowdown']:.2f}x)")
        report = Report("benchmarks.navigation")
        report.add(**m, threads=numba.get_num_threads(), wait_policy=os.environ.get("OMP_WAIT_POLICY"))
        report.write(args.json)
        return 0
    if args.quick:
        args.counts, args.seconds = [2000], [1.0, 4.0]
    report = Report("benchmarks.navigation")
    have_orca, have_jupedsim = available("pyrvo"), available("jupedsim")
    for name, have in (("pyrvo", have_orca), ("jupedsim", have_jupedsim)):
        if not have:
            print(f"{name} is not installed (pip install -e .[bench]): its rows are left out")
    threads = numba.get_num_threads()
    if overrides:
        print(f"our settings changed: {overrides}")
    if plugin:
        print(f"our navigation plugin's numbers changed: {plugin}")
    print(f"seed {args.seed}, dt = {DT:.4f} s, density 10,000 agents per 240 m x 240 m city; ours on {threads} "
          f"thread(s) ({numba.threading_layer() if hasattr(numba, 'threading_layer') else ''}; one below "
          f"{PARALLEL_FROM:,} agents), ORCA on 1")
    print(f"{'method':<6} {'agents':>9} {'t s':>6} {'ms/step':>10} {'ns/agent':>9} {'inside':>7} {'walls':>6} "
          f"{'overlaps':>9} {'min sep':>8} {'stuck':>7} {'progress':>9}")
    for n in args.counts:
        started = time.perf_counter()
        world = build(n, seed=args.seed, settings=overrides, plugin=plugin)
        setup = time.perf_counter() - started
        used = threads_for(n, world.parallel_from)  # a small crowd steps on one
        start = CrowdState.of(world)  # before our rows are re-sorted
        ours, timing = run_ours(world, args.seconds, timed=timed_steps(world, n))
        for m in ours:
            report.add(**metrics_row("ours", n, timing["simulate_ms"], m), threads=used, setup_s=setup,
                       median_step_ms=timing["median_step_ms"], p99_step_ms=timing["p99_step_ms"],
                       worst_step_ms=timing["worst_step_ms"],
                       settings=overrides, plugin=plugin, seed=args.seed,
                       **{f"{part}_ms": ms for part, ms in timing["parts"].items()})
            print(row("ours", n, timing["simulate_ms"], m))
        print(f"       setup {setup:.1f} s, wall {timing['wall_ms']:.2f} ms/step; SIMULATE's median step "
              f"{timing['median_step_ms']:.2f} ms, 99th percentile {timing['p99_step_ms']:.2f}, the slowest "
              f"{timing['worst_step_ms']:.2f}; by system "
              + ", ".join(f"{k} {v:.2f}" for k, v in timing["per_system"].items()))
        if timing["parts"]:
            print("       of which " + ", ".join(f"{k} {v:.2f}" for k, v in timing["parts"].items()))
        if have_orca and n <= args.orca_max:
            orca, orca_ms = run_orca(world, start, args.seconds, seed=args.seed + 1)
            for m in orca:
                report.add(**metrics_row("orca", n, orca_ms, m), threads=1,
                           ours_speedup=orca_ms / timing["simulate_ms"])
                print(row("orca", n, orca_ms, m))
            print(f"       ours is {orca_ms / timing['simulate_ms']:.1f}x faster per agent-step ({used} thread(s) "
                  "against 1)")
        if have_jupedsim and n <= args.jupedsim_max:
            jps, jps_ms, cores = run_jupedsim(world, start, args.seconds, seed=args.seed + 1,
                                                 dt=args.jupedsim_dt)
            for m in jps:
                report.add(**metrics_row("jps", n, jps_ms, m), cores=cores, dt_s=args.jupedsim_dt,
                           ours_speedup=jps_ms / timing["simulate_ms"])
                print(row("jps", n, jps_ms, m))
            print(f"       ours is {jps_ms / timing['simulate_ms']:.1f}x faster per agent-step ({used} thread(s) "
                  f"against JuPedSim keeping {cores:.2f} cores busy)")
        world.close()
    report.write(args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
