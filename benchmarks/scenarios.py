"""Standard pedestrian scenarios: ours, ORCA and JuPedSim in one harness, measured with PedPy.

Three scenarios of the experimental literature, each run by our shipped
SIMULATE systems (goals -> wall avoidance -> inter-collision grid ->
locomotion, default settings but for the goal rule a scenario needs), by
ORCA (RVO2 through ``pyrvo``: neighbour distance 2 m, 10 neighbours, time
horizons 2 s / 1 s, preferred velocity along our flow fields) and by
JuPedSim's collision-free speed model (defaults: time gap 1 s, neighbour
repulsion 8 / 0.1 m, wall repulsion 5 / 0.02 m; its own routing through
waypoints, 12 round the ring; dt 0.01 s as its authors advise). Ours and ORCA step at
dt = 1/30 s. Agents: radius 0.2 m, desired speeds N(1.34, 0.1) m/s
clipped to 1.0..1.7, the same start positions for all three.
Trajectories are recorded at 10 Hz and analysed with PedPy (Voronoi
density and speed, the cells bounded by the walls only, so they cover the
measurement area at any density; individual speed over +-0.5 s;
crossings of a measurement line):

- **corridor fundamental diagram**: a ring corridor (inner radius 4 m,
  outer 6 m, 2 m wide: the ring experiments' layout) filled to 0.5 ..
  3 persons/m^2, everyone walking anticlockwise (ours and ORCA along the
  corridor's tangent at any radius, JuPedSim through 12 waypoints); Voronoi density and
  speed in a 30-degree convex section after 20 s, averaged over the next 30 s;
  compared with Weidmann's curve ``v = 1.34 (1 - exp(-1.913 (1/rho -
  1/5.4)))`` (RMSE over the densities);
- **bottleneck**: 120 agents in a 10 m x 8 m room leave through an
  opening of 0.7 .. 1.8 m in a 0.2 m wall towards a goal 6 m beyond,
  until the room is empty or ``BOTTLENECK_S`` have passed (at measured
  flows the 0.7 m opening takes 90-143 s); the specific flow J/b is the
  slope of PedPy's N(t) at the opening between the 20th and 80th
  percentiles of the passages (measured crowds: 1.2 .. 1.9 /m/s, linear
  in b), and the time the last one crosses it when all do;
- **counterflow**: a 32 m x 4 m corridor left at |x| > 14.5, 40 agents (1.05 /m^2) or 100
  (2.6 /m^2) starting in each end's 9.5 m, all walking for the other end
  (ours and ORCA straight along the corridor, JuPedSim to an exit polygon
  there) and leaving it; the lane order parameter Phi(t) = mean over
  agents in the middle 10 m of ((same - opposite) / (same + opposite))^2,
  counting the others within 4 m along and 0.3 m across the corridor (0:
  mixed, 1: lanes), beside the same for the same positions with the two
  groups shuffled (what no lanes give at that density), the
  bidirectional specific flow rho * v in the middle 6 m against the
  unidirectional one the ring gave at the same density, and how many got
  through in 60 s.

    python -m benchmarks.scenarios [--quick] [--json PATH] [--plots DIR]
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import shapely

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.baselines import JuPedSim, Orca, available  # noqa: E402
from benchmarks.protocol import Report, arguments  # noqa: E402
from engine import World  # noqa: E402
from engine.city.model import City  # noqa: E402
from engine.errors import InvalidValueError  # noqa: E402
from systems.congestion import weidmann_speed  # noqa: E402
from systems.goals import FlowField  # noqa: E402
from systems.navigation import NavigationPlugin  # noqa: E402
from systems.navigation_settings import NavigationSettings  # noqa: E402

RADIUS = 0.2
SPEED = (1.34, 0.1)
DT = 1 / 30
DT_JUPEDSIM = 0.01
RECORD_HZ = 10
LEAVE = 1.0  # m: a leaving scenario's goals lie at least this far beyond its exits
ARRIVAL = (1.5, 0.5)  # m: arrival round the ring (all three); ours where agents leave (under LEAVE: none arrive)
COUNTERFLOW_SIDES = (40, 100)  # agents per side: 1.05 and 2.6 /m^2 where they start
BOTTLENECK_S = 240.0  # s: the most a bottleneck room is given to empty
SNAPSHOTS = (6.0, 10.0, 20.0)  # s: the counterflow's positions drawn (scenario_counterflow_crowd.png)
METHODS = ("ours", "orca", "jupedsim")


def weidmann(rho: np.ndarray) -> np.ndarray:
    """Weidmann's walking speed at density rho with v0 = 1.34 m/s (the reference the ring is compared with)."""
    return weidmann_speed(rho, 1.34)


# -- scenario geometry ------------------------------------------------------------------------
@dataclass
class Scenario:
    """Walls (footprint polygons), the walkable area, agents' starts, speeds and goals.

    Goals are points: agents head for ``goal_points[first_goal]``; with
    ``loop`` they go on to the next point (in order, round) on arrival,
    else they leave the scene once x is outside ``exit_x``, and every goal
    lies at least ``LEAVE`` m beyond an exit, so nobody arrives (and turns
    for another goal) before it leaves. With ``ends`` a goal stands for its
    end of a corridor: ours and ORCA head straight along x for it, not for
    its point (which from a corridor's edge would funnel everyone onto
    its centre line). With ``until_empty`` a run stops once everyone has
    left (``seconds`` at most).
    """

    name: str
    walls: list[np.ndarray]
    bounds: tuple[float, float, float, float]
    start: np.ndarray  # (n, 2)
    speed: np.ndarray  # (n,)
    goal_points: np.ndarray  # (k, 2)
    first_goal: np.ndarray  # (n,) int
    loop: bool
    seconds: float
    exit_x: tuple[float, float] = (-math.inf, math.inf)
    ends: bool = False
    until_empty: bool = False
    area: object = field(init=False)

    def __post_init__(self) -> None:
        if not self.loop:
            gx = self.goal_points[:, 0]
            past = np.maximum(self.exit_x[0] - gx, gx - self.exit_x[1])
            if not (past >= LEAVE).all():
                raise InvalidValueError(f"scenario {self.name}: goals {self.goal_points.tolist()} must lie {LEAVE} m "
                                        f"or more beyond an exit {self.exit_x}")
        box = shapely.box(*self.bounds)
        free = box.difference(shapely.union_all([shapely.Polygon(w) for w in self.walls])) if self.walls else box
        parts = list(free.geoms) if hasattr(free, "geoms") else [free]
        self.area = max(parts, key=lambda p: p.area)

    def place(self, rng: np.random.Generator, counts: list[int], regions: list) -> None:
        """Scatter ``counts[g]`` agents in ``regions[g]`` (group g heads for goal g), with speeds."""
        self.start = np.concatenate([scatter(self.area, n, rng, r) for n, r in zip(counts, regions)])
        self.speed = speeds(len(self.start), rng)
        self.first_goal = np.repeat(np.arange(len(counts)), counts)

    def gone(self, xz: np.ndarray) -> np.ndarray:
        """Bool (n,): these positions have left the scene."""
        return (xz[:, 0] < self.exit_x[0]) | (xz[:, 0] > self.exit_x[1])


def circle(radius: float, k: int = 96) -> np.ndarray:
    a = np.linspace(0.0, 2 * np.pi, k, endpoint=False)
    return np.stack([radius * np.cos(a), radius * np.sin(a)], axis=1)


def slab(a: tuple[float, float], b: tuple[float, float], thickness: float = 0.2) -> np.ndarray:
    """A wall of ``thickness`` m on the left of the segment a -> b (a quadrilateral)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    d = (b - a) / np.linalg.norm(b - a)
    n = np.array([-d[1], d[0]]) * thickness
    return np.array([a, b, b + n, a + n])


def scatter(area, n: int, rng: np.random.Generator, region=None) -> np.ndarray:
    """``n`` points in ``region`` (default: the area), at least 2 r + 2 cm apart and r + 2 cm from its edge."""
    region = area if region is None else region.intersection(area)
    inner = region.buffer(-(RADIUS + 0.02))
    x0, z0, x1, z1 = inner.bounds
    points = np.empty((0, 2))
    tries = 0
    while len(points) < n:
        tries += 1
        if tries > 400 * max(n, 1):
            raise RuntimeError(f"could not place {n} agents of radius {RADIUS} m in {region.area:.1f} m^2")
        p = rng.uniform((x0, z0), (x1, z1))
        if not inner.contains(shapely.Point(*p)):
            continue
        if len(points) and np.min(np.hypot(*(points - p).T)) < 2 * RADIUS + 0.02:
            continue
        points = np.vstack([points, p])
    return points


def speeds(n: int, rng: np.random.Generator) -> np.ndarray:
    return np.clip(rng.normal(SPEED[0], SPEED[1], n), 1.0, 1.7)


RING = (4.0, 6.0)
SECTOR = math.radians(30.0)


def ring(density: float, seed: int, seconds: float = 50.0) -> Scenario:
    rin, rout = RING
    outer = circle(rout)
    walls = [circle(rin)] + [slab(b, a, 0.5) for a, b in zip(outer, np.roll(outer, -1, 0))]
    mid = 0.5 * (rin + rout)
    points = np.array([(mid * math.cos(a), mid * math.sin(a)) for a in np.radians([0.0, 120.0, 240.0])])
    scn = Scenario(f"ring {density:g}/m2", walls, (-6.4, -6.4, 6.4, 6.4), np.zeros((0, 2)), np.zeros(0), points,
                   np.zeros(0, int), True, seconds)
    rng = np.random.default_rng(seed)
    scn.place(rng, [int(round(density * scn.area.area))], [None])
    theta = np.arctan2(scn.start[:, 1], scn.start[:, 0]) % (2 * np.pi)
    scn.first_goal = (np.floor(theta / (2 * np.pi / 3)).astype(int) + 1) % 3  # the waypoint ahead, anticlockwise
    return scn


def bottleneck(width: float, seed: int, n: int = 120) -> Scenario:
    """Room x in [-10, 0], |z| < 4; a 0.2 m wall at x = 0 with an opening |z| < width / 2; outside to x = 8."""
    h = width / 2
    walls = [np.array([(0.0, -4.0), (0.2, -4.0), (0.2, -h), (0.0, -h)]),
             np.array([(0.0, h), (0.2, h), (0.2, 4.0), (0.0, 4.0)])]
    scn = Scenario(f"bottleneck {width:g} m", walls, (-10.0, -4.0, 8.0, 4.0), np.zeros((0, 2)), np.zeros(0),
                   np.array([(6.0, 0.0)]), np.zeros(0, int), False, BOTTLENECK_S, exit_x=(-math.inf, 3.0),
                   until_empty=True)
    scn.place(np.random.default_rng(seed), [n], [shapely.box(-10.0, -4.0, -0.5, 4.0)])
    return scn


def counterflow(seed: int, per_side: int = 100, seconds: float = 60.0) -> Scenario:
    """A 32 m x 4 m corridor left at |x| > 14.5; ``per_side`` agents start in each end's 9.5 m and walk to the
    other end."""
    scn = Scenario(f"counterflow {per_side}", [], (-16.0, -2.0, 16.0, 2.0), np.zeros((0, 2)), np.zeros(0),
                   np.array([(15.5, 0.0), (-15.5, 0.0)]), np.zeros(0, int), False, seconds, exit_x=(-14.5, 14.5),
                   ends=True)
    scn.place(np.random.default_rng(seed), [per_side, per_side],
              [shapely.box(-14.5, -2.0, -5.0, 2.0), shapely.box(5.0, -2.0, 14.5, 2.0)])
    return scn


# -- the three simulators -------------------------------------------------------------------------
@dataclass
class Run:
    """Recorded trajectories: frames of (ids (m,), xz (m, 2)) at RECORD_HZ, and the mean step time."""

    frames: list[tuple[np.ndarray, np.ndarray]]
    step_ms: float
    agents: int


def record_every(dt: float) -> int:
    return max(1, round(1.0 / (RECORD_HZ * dt)))


def city_of(scn: Scenario) -> City:
    """The scenario's walls as 3 m footprints (a wall-less scenario gets one far outside its bounds)."""
    walls = scn.walls or [np.array([(1e3, 1e3), (1e3 + 1, 1e3), (1e3, 1e3 + 1)])]
    return City(walls, np.full(len(walls), 3.0), np.asarray(scn.bounds, np.float64), name=scn.name)


OURS: dict = {}  # NavigationSettings overrides from --set
OURS_PLUGIN: dict = {}  # NavigationPlugin numbers of ours changed by --plugin (experiments)


def ring_field(goal_points: np.ndarray, x0: float, z0: float, cell: float, shape: tuple[int, int]) -> FlowField:
    """The ring's desired direction: anticlockwise along the corridor at any radius (heading the tangent,
    distance the arc at mid radius to each goal ahead), as walkers in the ring experiments are told."""
    nz, nx = shape
    cz, cx = np.meshgrid(z0 + (np.arange(nz) + 0.5) * cell, x0 + (np.arange(nx) + 0.5) * cell, indexing="ij")
    theta = np.arctan2(cz, cx)
    heading = np.mod(np.arctan2(-np.sin(theta), np.cos(theta)), 2 * np.pi)  # the tangent (-sin, cos) as atan2(x, z)
    mid = float(np.hypot(*goal_points[0]))
    goals = np.arctan2(goal_points[:, 1], goal_points[:, 0])
    distance = np.stack([mid * np.mod(g - theta, 2 * np.pi) for g in goals]).astype(np.float32)
    return FlowField.given(goal_points, distance, np.broadcast_to(heading, distance.shape), x0, z0, cell)


def ends_field(goal_points: np.ndarray, x0: float, z0: float, cell: float, shape: tuple[int, int]) -> FlowField:
    """Straight along x for each goal's end of the corridor (heading +x or -x, distance the x still to go), as
    walkers told to cross to the other end walk: for the end, not for a point on it."""
    nz, nx = shape
    cx = np.broadcast_to(x0 + (np.arange(nx) + 0.5) * cell, (nz, nx))
    distance = np.stack([np.abs(gx - cx) for gx in goal_points[:, 0]]).astype(np.float32)
    heading = np.stack([np.where(gx > cx, 0.5 * np.pi, 1.5 * np.pi)  # +x is atan2(1, 0), -x atan2(-1, 0)
                        for gx in goal_points[:, 0]]).astype(np.float32)
    return FlowField.given(goal_points, distance, heading, x0, z0, cell)


def scenario_field(scn: Scenario, world: World) -> FlowField:
    """The flow field agents steer by: the ring's tangent, the corridor's ends, else the plugin's (shortest paths
    to the goals)."""
    field = world.resource(FlowField)
    if scn.loop or scn.ends:
        field = (ring_field if scn.loop else ends_field)(scn.goal_points, field.x0, field.z0, field.cell,
                                                        field.distance.shape[1:])
        world.insert(field)
    return field


def run_ours(scn: Scenario) -> Run:
    """Our shipped SIMULATE systems on the scenario (arrival ``ARRIVAL``, goals in order, ``OURS`` and
    ``OURS_PLUGIN`` overrides); the time per step leaves out the first (compilation, when the kernels are not
    cached)."""
    settings = NavigationSettings(**{"arrival": ARRIVAL[0] if scn.loop else ARRIVAL[1], "arrival_spread": 0.0,
                                     "route": "cycle", "patience": math.inf, **OURS})
    world = World(seed=0, capacity=max(len(scn.start), 1))
    plugin = NavigationPlugin(**{"city": city_of(scn), "cell": 0.1, "goal_points": scn.goal_points,
                                 "settings": settings, **OURS_PLUGIN})
    world.add_plugin(plugin)
    plugin.place(world, scn.start, radius=RADIUS)
    world.agents["speed"] = scn.speed.astype(np.float32)
    world.agents["goal"] = scn.first_goal.astype(np.int32)
    world.agents["bearing"] = world.agents["heading"] = field_heading(scenario_field(scn, world), scn.first_goal,
                                                                      scn.start)
    world.finalize()
    steps, every = round(scn.seconds / DT), record_every(DT)
    frames, sim, timed = [], 0.0, 0
    for k in range(steps + 1):
        if k % every == 0:
            frames.append((world.agents.ids.copy(), world.agents["position"][:, [0, 2]].astype(np.float64)))
        if k == steps:
            break
        world.step(DT)
        if k > 0:  # the first step compiles the kernels when uncached
            sim, timed = sim + sum(world.timings.values()), timed + 1
        gone = scn.gone(world.agents["position"][:, [0, 2]])
        if gone.any():
            world.despawn(world.agents.ids[gone])
        if scn.until_empty and world.agents.count == 0:
            break
    world.close()
    return Run(frames, sim / max(timed, 1), len(scn.start))


def field_heading(field: FlowField, goal: np.ndarray, xz: np.ndarray) -> np.ndarray:
    """The flow field's heading (n,) float32 at points (straight for the goal where it has none)."""
    nz, nx = field.way.shape[1:]
    i = np.clip(((xz[:, 1] - field.z0) / field.cell).astype(int), 0, nz - 1)
    j = np.clip(((xz[:, 0] - field.x0) / field.cell).astype(int), 0, nx - 1)
    h = field.heading_at(goal, i, j).astype(np.float64)
    direct = np.arctan2(field.goals_xz[goal, 0] - xz[:, 0], field.goals_xz[goal, 1] - xz[:, 1])
    return np.mod(np.where(np.isfinite(h), h, direct), 2 * np.pi).astype(np.float32)


def run_orca(scn: Scenario) -> Run:
    """ORCA with our flow fields' headings as its preferred velocity and our goal rule."""
    world = World(seed=0, capacity=1)
    world.add_plugin(NavigationPlugin(city=city_of(scn), cell=0.1, goal_points=scn.goal_points))
    field = scenario_field(scn, world)
    world.close()
    n = len(scn.start)
    orca = Orca(DT, scn.start, np.full(n, RADIUS), scn.speed, scn.walls)
    ids, goal, pos, speed = np.arange(n), scn.first_goal.copy(), scn.start.copy(), scn.speed
    alive = np.ones(n, bool)
    steps, every = round(scn.seconds / DT), record_every(DT)
    frames = []
    for k in range(steps + 1):
        if k % every == 0:
            frames.append((ids[alive], pos[alive].copy()))
        if k == steps:
            break
        if scn.loop:
            gx, gz = scn.goal_points[goal].T
            arrived = (pos[:, 0] - gx) ** 2 + (pos[:, 1] - gz) ** 2 < ARRIVAL[0] ** 2
            goal[arrived] = (goal[arrived] + 1) % len(scn.goal_points)
        h = field_heading(field, goal, pos).astype(np.float64)
        v = np.where(alive, speed, 0.0)[:, None] * np.stack([np.sin(h), np.cos(h)], axis=1)
        pos = orca.step(v)
        alive &= ~scn.gone(pos)
        if scn.until_empty and not alive.any():
            break
        for a in np.flatnonzero(~alive):  # parked far away, where nobody meets them
            orca.sim.set_agent_position(int(a), (1e4 + 10.0 * a, 1e4))
    return Run(frames, orca.step_ms, n)


def run_jupedsim(scn: Scenario) -> Run:
    """JuPedSim's collision-free speed model on the walkable area: waypoint loops, or exits beyond exit_x."""
    sim = JuPedSim(DT_JUPEDSIM, scn.area, RADIUS)
    x0, z0, x1, z1 = scn.bounds
    journeys = {}
    for g in np.unique(scn.first_goal):
        if scn.loop:  # its straight-line routing between waypoints: 4 per leg, so the way round follows the ring
            a0 = math.atan2(scn.goal_points[g, 1], scn.goal_points[g, 0])
            mid = float(np.hypot(*scn.goal_points[g]))
            order = [(mid * math.cos(a0 + a), mid * math.sin(a0 + a)) for a in np.radians(np.arange(0.0, 360.0, 30.0))]
            journeys[g] = sim.journey(order, distance=ARRIVAL[0])
        else:
            gx = scn.goal_points[g, 0]
            lo, hi = (scn.exit_x[1], x1) if gx > scn.exit_x[1] else (x0, scn.exit_x[0])
            journeys[g] = sim.journey([], exit_polygon=shapely.box(lo, z0, hi, z1).intersection(scn.area))
    ids = np.empty(len(scn.start), np.int64)
    for g, journey in journeys.items():
        rows = np.flatnonzero(scn.first_goal == g)
        ids[rows] = sim.add(scn.start[rows], scn.speed[rows], journey)
    remap = {int(i): r for r, i in enumerate(ids)}
    steps, every = round(scn.seconds / DT_JUPEDSIM), record_every(DT_JUPEDSIM)
    frames = []
    for k in range(steps + 1):
        if k % every == 0:
            got, xz = sim.positions()
            frames.append((np.array([remap[int(i)] for i in got], np.int64), xz))
            if scn.until_empty and len(got) == 0:
                break
        if k == steps:
            break
        sim.step()
    return Run(frames, sim.step_ms * (DT / DT_JUPEDSIM), len(scn.start))


RUNNERS = {"ours": run_ours, "orca": run_orca, "jupedsim": run_jupedsim}


# -- measurement (PedPy) --------------------------------------------------------------------------
def trajectories(run: Run, since: float = 0.0):
    """The run's frames from ``since`` s on as PedPy trajectory data."""
    import pandas as pd
    import pedpy

    first = int(round(since * RECORD_HZ))
    parts = [pd.DataFrame({"id": ids, "frame": f, "x": xz[:, 0], "y": xz[:, 1]})
             for f, (ids, xz) in enumerate(run.frames) if f >= first and len(ids)]
    return pedpy.TrajectoryData(data=pd.concat(parts, ignore_index=True), frame_rate=RECORD_HZ)


def voronoi_density_speed(run: Run, scn: Scenario, area, since: float, until: float = math.inf):
    """Per-frame Voronoi density (/m^2) and speed (m/s) in ``area`` (shapely) from ``since`` s: (frames, rho, v)."""
    import pedpy

    traj = trajectories(run, since)
    walkable = pedpy.WalkableArea(scn.area)
    measurement = pedpy.MeasurementArea(area)
    voronoi = pedpy.compute_individual_voronoi_polygons(traj_data=traj, walkable_area=walkable)
    density, intersecting = pedpy.compute_voronoi_density(individual_voronoi_data=voronoi,
                                                          measurement_area=measurement)
    speed = pedpy.compute_individual_speed(traj_data=traj, frame_step=RECORD_HZ // 2,
                                           speed_calculation=pedpy.SpeedCalculation.BORDER_SINGLE_SIDED)
    vspeed = pedpy.compute_voronoi_speed(traj_data=traj, individual_speed=speed,
                                         individual_voronoi_intersection=intersecting, measurement_area=measurement)
    merged = density.merge(vspeed, on="frame")
    merged = merged[merged["frame"] < until * RECORD_HZ]
    return merged["frame"].to_numpy(), merged["density"].to_numpy(), merged["speed"].to_numpy()


def ring_sector() -> object:
    """The measurement area: a convex quadrilateral inside the ring, across it, ``SECTOR`` wide (PedPy takes
    convex areas): its inner edge touches the inner wall, its outer corners the outer wall."""
    rin, rout = RING
    h = SECTOR / 2
    inner = rin / math.cos(h)
    return shapely.Polygon([(inner * math.cos(-h), inner * math.sin(-h)), (rout * math.cos(-h), rout * math.sin(-h)),
                            (rout * math.cos(h), rout * math.sin(h)), (inner * math.cos(h), inner * math.sin(h))])


def measure_ring(run: Run, scn: Scenario, warm: float) -> dict:
    _, rho, v = voronoi_density_speed(run, scn, ring_sector(), warm)
    return {"density": float(np.mean(rho)), "speed": float(np.mean(v))}


def passage_times(run: Run, x: float) -> np.ndarray:
    """The time (s, sorted) of each agent's first recorded position past x (all start before it)."""
    past = [(ids[xz[:, 0] > x], f) for f, (ids, xz) in enumerate(run.frames)]
    ids = np.concatenate([i for i, _ in past] + [np.zeros(0, np.int64)])
    frame = np.concatenate([np.full(len(i), f) for i, f in past] + [np.zeros(0, np.int64)])
    _, first = np.unique(ids, return_index=True)  # frames in order: each id's first is its earliest
    return np.sort(frame[first] / RECORD_HZ)


def measure_bottleneck(run: Run, width: float) -> dict:
    """J from PedPy's N(t) at the opening (x = 0.1); how many passed and when the last did (the room empty) from
    each agent's first recorded position past it, as PedPy 1.5's N(t) misses a passage whose sample lands within
    its 1e-5 m of the line (neither the movement ending there nor the next one, which starts past it, counts)."""
    import pedpy

    line = pedpy.MeasurementLine([(0.1, -width / 2), (0.1, width / 2)])
    nt, _ = pedpy.compute_n_t(traj_data=trajectories(run), measurement_line=line)
    times = nt["time"].to_numpy()
    counts = nt["cumulative_pedestrians"].to_numpy()
    total = int(counts.max()) if counts.size else 0
    out = passage_times(run, 0.1)
    emptied = float(out[-1]) if len(out) == run.agents else math.nan
    if total < 10:
        return {"passed": len(out), "flow": math.nan, "specific_flow": math.nan, "emptied_s": emptied}
    lo, hi = np.searchsorted(counts, 0.2 * total), np.searchsorted(counts, 0.8 * total)
    slope = np.polyfit(times[lo:hi + 1], counts[lo:hi + 1], 1)[0] if hi > lo else math.nan
    return {"passed": len(out), "flow": float(slope), "specific_flow": float(slope / width), "emptied_s": emptied}


def lane_order(ids: np.ndarray, xz: np.ndarray, group: np.ndarray, middle: float = 5.0, along: float = 4.0,
               across: float = 0.3) -> float:
    """Phi: mean over agents with |x| < middle of ((same - opposite) / (same + opposite))^2, the others counted
    within ``along`` m in x and ``across`` m in z (agents with nobody there are left out); nan: nobody."""
    g = group[ids]
    inside = np.abs(xz[:, 0]) < middle
    values = []
    for a in np.flatnonzero(inside):
        near = (np.abs(xz[:, 0] - xz[a, 0]) < along) & (np.abs(xz[:, 1] - xz[a, 1]) < across)
        near[a] = False
        same, other = int((g[near] == g[a]).sum()), int((g[near] != g[a]).sum())
        if same + other:
            values.append(((same - other) / (same + other)) ** 2)
    return float(np.mean(values)) if values else math.nan


def measure_counterflow(run: Run, scn: Scenario, fd: dict) -> dict:
    """Phi(t), and for the busy frames (density >= 0.5 in the middle 6 m) mean Phi, Phi of the same positions with
    the groups shuffled (seeded), density and flow, and the ring's flow ``fd`` (density: speed) gave at that density
    (nan outside its densities, 10% either way); ``passed``: the agents that left the corridor."""
    times = np.arange(len(run.frames)) / RECORD_HZ
    phi = np.array([lane_order(ids, xz, scn.first_goal) for ids, xz in run.frames])
    shuffled = np.random.default_rng(0).permutation(scn.first_goal)
    mixed = np.array([lane_order(ids, xz, shuffled) for ids, xz in run.frames])
    passed = run.agents - len(run.frames[-1][0])
    snapshots = [(t, *run.frames[round(t * RECORD_HZ)]) for t in SNAPSHOTS if round(t * RECORD_HZ) < len(run.frames)]
    snapshots = [(t, xz, scn.first_goal[ids]) for t, ids, xz in snapshots]
    frames, rho, v = voronoi_density_speed(run, scn, shapely.box(-3.0, -2.0, 3.0, 2.0), 0.0)
    busy = rho >= 0.5
    if not busy.any():
        return {"phi": phi, "t": times, "phi_busy": math.nan, "phi_mixed": math.nan, "density": math.nan,
                "flow": math.nan, "flow_uni": math.nan, "passed": passed, "snapshots": snapshots}
    rho_b, flow_b = float(np.mean(rho[busy])), float(np.mean(rho[busy] * v[busy]))
    uni = math.nan
    if fd:
        d = np.array(sorted(fd))
        if d[0] / 1.1 <= rho_b <= d[-1] * 1.1:  # else outside the ring's densities: not extrapolated
            uni = float(np.interp(rho_b, d, [k * fd[k] for k in d]))
    window = (times >= frames[busy][0] / RECORD_HZ) & (times <= frames[busy][-1] / RECORD_HZ)
    return {"phi": phi, "t": times, "phi_busy": float(np.nanmean(phi[window])),
            "phi_mixed": float(np.nanmean(mixed[window])), "density": rho_b, "flow": flow_b, "flow_uni": uni,
            "passed": passed, "snapshots": snapshots}


# -- the benchmark ------------------------------------------------------------------------------
def plot(results: dict, out: Path) -> list[Path]:
    """fd.png, bottleneck.png, counterflow.png and counterflow_crowd.png (positions at ``SNAPSHOTS``) into ``out``
    (matplotlib, optional)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    written = []
    colours = {"ours": "C0", "orca": "C1", "jupedsim": "C2"}
    fig, ax = plt.subplots(figsize=(6, 4))
    rho = np.linspace(0.3, 4.0, 100)
    ax.plot(rho, weidmann(rho), "k--", label="Weidmann")
    for method, points in results["ring"].items():
        d = np.array([p["density"] for p in points])
        v = np.array([p["speed"] for p in points])
        ax.plot(d, v, "o-", color=colours[method], label=method)
    ax.set(xlabel="Voronoi density (1/m$^2$)", ylabel="speed (m/s)", title="ring corridor fundamental diagram")
    ax.legend()
    written.append(out / "scenario_fd.png")
    fig.savefig(written[-1], dpi=120, bbox_inches="tight")
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.axhspan(1.2, 1.9, color="0.9", label="measured crowds")
    for method, points in results["bottleneck"].items():
        ax.plot([p["width"] for p in points], [p["specific_flow"] for p in points], "o-", color=colours[method],
                label=method)
    ax.set(xlabel="opening width b (m)", ylabel="J / b (1/m/s)", title="bottleneck specific flow")
    ax.legend()
    written.append(out / "scenario_bottleneck.png")
    fig.savefig(written[-1], dpi=120, bbox_inches="tight")
    sides = sorted(results["counterflow"])
    fig, axes = plt.subplots(1, len(sides), figsize=(6 * len(sides), 4), squeeze=False)
    for ax, per_side in zip(axes[0], sides):
        for method, m in results["counterflow"][per_side].items():
            ax.plot(m["t"], m["phi"], color=colours[method], label=method)
        ax.set(xlabel="time (s)", ylabel="lane order parameter", ylim=(0, 1),
               title=f"counterflow corridor, {per_side} a side")
        ax.legend()
    written.append(out / "scenario_counterflow.png")
    fig.savefig(written[-1], dpi=120, bbox_inches="tight")
    rows = [(per_side, method, m) for per_side in sides for method, m in results["counterflow"][per_side].items()]
    fig, axes = plt.subplots(len(rows), len(SNAPSHOTS), figsize=(5 * len(SNAPSHOTS), 0.9 * len(rows) + 0.6),
                             squeeze=False)
    for (per_side, method, m), line in zip(rows, axes):
        for ax, (t, xz, group) in zip(line, m["snapshots"]):
            ax.scatter(xz[:, 0], xz[:, 1], s=6, c=np.where(group == 0, "C3", "C0"))
            ax.set(xlim=(-16, 16), ylim=(2, -2), xticks=[], yticks=[], aspect="equal")  # +z down: from above
            ax.set_title(f"{method}, {per_side} a side, {t:g} s", fontsize=8)
        for ax in line[len(m["snapshots"]):]:
            ax.axis("off")
    fig.suptitle("counterflow corridor seen from above (+x right, +z down): red walks right, blue left", fontsize=9)
    written.append(out / "scenario_counterflow_crowd.png")
    fig.savefig(written[-1], dpi=120, bbox_inches="tight")
    plt.close("all")
    return written


def main(argv: list[str] | None = None) -> int:
    parser = arguments("standard pedestrian scenarios: ours, ORCA and JuPedSim, measured with PedPy")
    parser.add_argument("--plots", type=Path, metavar="DIR", help="write the four PNG plots to DIR")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS))
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        help="override one of our NavigationSettings (experiments; printed with the results)")
    parser.add_argument("--plugin", action="append", default=[], metavar="NAME=VALUE",
                        help="override one of our NavigationPlugin's numbers (grid_cell, ...; printed likewise)")
    args = parser.parse_args(argv)
    OURS.clear()
    OURS_PLUGIN.clear()
    try:
        OURS.update(NavigationSettings.overrides(args.set))
        OURS_PLUGIN.update(NavigationPlugin.overrides(args.plugin))
    except InvalidValueError as error:
        parser.error(str(error))
    if OURS:
        print(f"our settings changed: {OURS}")
    if OURS_PLUGIN:
        print(f"our navigation plugin's numbers changed: {OURS_PLUGIN}")
    densities, widths, ring_s, warm, bottleneck_n, sides = (
        ([1.0, 2.0], [0.9, 1.5], 20.0, 8.0, 60, COUNTERFLOW_SIDES[:1]) if args.quick
        else ([0.5, 1.0, 1.5, 2.0, 2.5, 3.0], [0.7, 0.9, 1.2, 1.5, 1.8], 50.0, 20.0, 120, COUNTERFLOW_SIDES))
    if not available("pedpy"):
        print("pedpy is not installed (pip install -e .[bench]): the scenarios cannot be measured")
        return 1
    methods = [m for m in args.methods if m == "ours" or available({"orca": "pyrvo", "jupedsim": "jupedsim"}[m])]
    for m in set(args.methods) - set(methods):
        print(f"{m} is not installed (pip install -e .[bench]): its rows are left out")
    report = Report("benchmarks.scenarios")
    results: dict = {"ring": {}, "bottleneck": {}, "counterflow": {}}
    started = time.perf_counter()
    print(f"radius {RADIUS} m, speeds N{SPEED} m/s clipped 1.0..1.7, dt {DT:.4f} s (JuPedSim {DT_JUPEDSIM} s), "
          f"PedPy at {RECORD_HZ} Hz")
    print("\n-- ring corridor fundamental diagram (reference: Weidmann)")
    print(f"{'method':<9} {'target':>7} {'density':>8} {'speed':>7} {'Weidmann':>9} {'ms/step':>8}")
    for method in methods:
        points = []
        for rho in densities:
            scn = ring(rho, args.seed, ring_s)
            run = RUNNERS[method](scn)
            m = measure_ring(run, scn, warm)
            m.update(target=rho, weidmann=float(weidmann(m["density"])), step_ms=run.step_ms, agents=run.agents)
            points.append(m)
            print(f"{method:<9} {rho:>7.1f} {m['density']:>8.2f} {m['speed']:>7.2f} {m['weidmann']:>9.2f} "
                  f"{run.step_ms:>8.2f}")
        rmse = float(np.sqrt(np.mean([(p["speed"] - p["weidmann"]) ** 2 for p in points])))
        print(f"{method:<9} RMSE against Weidmann {rmse:.3f} m/s (target for ours <= 0.15)")
        results["ring"][method] = points
        for p in points:
            report.add(scenario="ring", method=method, target_density=p["target"], density=p["density"],
                       speed_mps=p["speed"], weidmann_mps=p["weidmann"], rmse_mps=rmse, step_ms=p["step_ms"],
                       agents=p["agents"])
    print("\n-- bottleneck (reference: J/b 1.2-1.9 /m/s, linear in b)")
    print(f"{'method':<9} {'b m':>5} {'passed':>7} {'out s':>6} {'J 1/s':>7} {'J/b':>6} {'ms/step':>8}")
    for method in methods:
        points = []
        for width in widths:
            run = RUNNERS[method](bottleneck(width, args.seed, bottleneck_n))
            m = measure_bottleneck(run, width)
            m.update(width=width, step_ms=run.step_ms)
            points.append(m)
            print(f"{method:<9} {width:>5.2f} {m['passed']:>7} {m['emptied_s']:>6.1f} {m['flow']:>7.2f} "
                  f"{m['specific_flow']:>6.2f} {run.step_ms:>8.2f}")
        b = np.array([p["width"] for p in points])
        j = np.array([p["flow"] for p in points])
        ok = np.isfinite(j)
        r2 = math.nan
        if ok.sum() >= 2:
            fit = np.polyval(np.polyfit(b[ok], j[ok], 1), b[ok])
            r2 = float(1 - np.sum((j[ok] - fit) ** 2) / max(np.sum((j[ok] - j[ok].mean()) ** 2), 1e-12))
        print(f"{method:<9} J linear in b: R^2 {r2:.3f}")
        results["bottleneck"][method] = points
        for p in points:
            report.add(scenario="bottleneck", method=method, width_m=p["width"], passed=p["passed"],
                       emptied_s=p["emptied_s"], flow_per_s=p["flow"], specific_flow=p["specific_flow"], r2=r2,
                       step_ms=p["step_ms"])
    print("\n-- counterflow corridor (reference: lanes form, Phi above Phi mixed; bidirectional flow below "
          "unidirectional)")
    print(f"{'method':<9} {'a side':>6} {'Phi busy':>9} {'mixed':>6} {'Phi end':>8} {'density':>8} {'J bi':>6} "
          f"{'J uni':>6} {'passed':>7} {'ms/step':>8}")
    for per_side in sides:
        results["counterflow"][per_side] = {}
        for method in methods:
            scn = counterflow(args.seed, per_side)
            run = RUNNERS[method](scn)
            fd = {p["density"]: p["speed"] for p in results["ring"].get(method, [])}
            m = measure_counterflow(run, scn, fd)
            results["counterflow"][per_side][method] = m
            end = m["phi"][np.isfinite(m["phi"])]
            print(f"{method:<9} {per_side:>6} {m['phi_busy']:>9.2f} {m['phi_mixed']:>6.2f} "
                  f"{end[-1] if end.size else math.nan:>8.2f} {m['density']:>8.2f} {m['flow']:>6.2f} "
                  f"{m['flow_uni']:>6.2f} {m['passed']:>3}/{run.agents:<3} {run.step_ms:>8.2f}")
            report.add(scenario="counterflow", method=method, per_side=per_side, lane_order=m["phi_busy"],
                       lane_order_mixed=m["phi_mixed"], density=m["density"], bidirectional_flow=m["flow"],
                       unidirectional_flow=m["flow_uni"], passed=m["passed"], agents=run.agents,
                       step_ms=run.step_ms)
    if args.plots:
        try:
            for path in plot(results, args.plots):
                print(f"wrote {path}")
        except ImportError:
            print("matplotlib is not installed (pip install -e .[plot]): no plots")
    print(f"\n{time.perf_counter() - started:.0f} s")
    report.write(args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
