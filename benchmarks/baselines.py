"""The crowd simulators we compare against, behind one small interface (optional: ``pip install -e .[bench]``).

- :class:`Orca`: RVO2's ORCA through ``pyrvo`` (C++, one thread: the build
  has no OpenMP), walls as obstacle polygons;
- :class:`JuPedSim`: the Juelich pedestrian simulator's collision-free
  speed model (Tordeux et al. 2016, validated against measured crowds),
  its walkable area a shapely polygon.

Each takes start positions, steps with a preferred velocity (ORCA) or
towards waypoints (JuPedSim) and returns positions; each times only its own
step call, so Python bookkeeping around it is left out in its favour.
"""

from __future__ import annotations

import time

import numpy as np


def available(module: str) -> bool:
    """Whether an optional baseline's module imports."""
    try:
        __import__(module)
    except ImportError:
        return False
    return True


class Orca:
    """ORCA (RVO2) with agents of the given radii, walls as polygons (vertices counter-clockwise or not)."""

    def __init__(self, dt: float, xz: np.ndarray, radius: np.ndarray, max_speed: np.ndarray,
                 walls: list[np.ndarray], neighbour_dist: float = 2.0, max_neighbours: int = 10,
                 time_horizon: float = 2.0, time_horizon_obstacles: float = 1.0) -> None:
        import pyrvo

        self.sim = sim = pyrvo.RVOSimulator()
        sim.set_time_step(dt)
        sim.set_agent_defaults(neighbour_dist, max_neighbours, time_horizon, time_horizon_obstacles,
                               float(np.max(radius)), float(np.max(max_speed)))
        for (x, z), r, v in zip(np.asarray(xz, np.float64), radius, max_speed):
            a = sim.add_agent((float(x), float(z)))
            sim.set_agent_radius(a, float(r))
            sim.set_agent_max_speed(a, float(v))
        for ring in walls:
            ring = np.asarray(ring, np.float64)
            area = 0.5 * np.sum(ring[:, 0] * np.roll(ring[:, 1], -1) - np.roll(ring[:, 0], -1) * ring[:, 1])
            sim.add_obstacle([(float(a), float(b)) for a, b in (ring if area > 0 else ring[::-1])])
        sim.process_obstacles()
        self.n = len(xz)
        self.seconds = 0.0
        self.steps = 0

    def step(self, preferred: np.ndarray) -> np.ndarray:
        """One step with preferred velocities (n, 2); returns the positions (n, 2) float64."""
        sim = self.sim
        for a, (vx, vz) in enumerate(np.asarray(preferred, np.float64)):
            sim.set_agent_pref_velocity(a, (float(vx), float(vz)))
        start = time.perf_counter()
        sim.do_step()
        self.seconds += time.perf_counter() - start
        self.steps += 1
        return self.positions()

    def positions(self) -> np.ndarray:
        return np.array([self.sim.get_agent_position(a).to_tuple() for a in range(self.n)], np.float64)

    @property
    def step_ms(self) -> float:
        return self.seconds * 1e3 / max(self.steps, 1)


class JuPedSim:
    """JuPedSim's collision-free speed model in a walkable ``area`` (shapely polygon, holes allowed)."""

    def __init__(self, dt: float, area, radius: float = 0.2, time_gap: float = 1.0) -> None:
        import jupedsim as jps

        self.jps = jps
        self.sim = jps.Simulation(model=jps.CollisionFreeSpeedModel(), geometry=area, dt=dt)
        self.radius, self.time_gap = float(radius), float(time_gap)
        self.seconds = self.cpu_seconds = 0.0
        self.steps = 0

    def journey(self, waypoints: list[tuple[float, float]], distance: float = 1.0, exit_polygon=None) -> tuple:
        """A journey through ``waypoints`` (each reached within ``distance``), then an exit if given;
        returns (journey id, first stage id)."""
        sim, jps = self.sim, self.jps
        stages = [sim.add_waypoint_stage((float(x), float(z)), distance) for x, z in waypoints]
        if exit_polygon is not None:
            stages.append(sim.add_exit_stage(exit_polygon))
        journey = jps.JourneyDescription(stages)
        for a, b in zip(stages, stages[1:]):
            journey.set_transition_for_stage(a, jps.Transition.create_fixed_transition(b))
        if exit_polygon is None and len(stages) > 1:  # a loop: the last waypoint leads back to the first
            journey.set_transition_for_stage(stages[-1], jps.Transition.create_fixed_transition(stages[0]))
        return sim.add_journey(journey), stages[0]

    def add(self, xz: np.ndarray, speed: np.ndarray, journey: tuple) -> list[int]:
        """Agents at xz (n, 2) with desired speeds (n,) on ``journey``; returns their ids."""
        ids = []
        for (x, z), v in zip(np.asarray(xz, np.float64), speed):
            ids.append(self.sim.add_agent(self.jps.CollisionFreeSpeedModelAgentParameters(
                journey_id=journey[0], stage_id=journey[1], position=(float(x), float(z)), desired_speed=float(v),
                radius=self.radius, time_gap=self.time_gap)))
        return ids

    def step(self) -> None:
        start, cpu = time.perf_counter(), time.process_time()
        self.sim.iterate()
        self.seconds += time.perf_counter() - start
        self.cpu_seconds += time.process_time() - cpu
        self.steps += 1

    @property
    def cores(self) -> float:
        """CPU time over wall time of its steps: the cores it kept busy (about 1: it runs on one thread)."""
        return self.cpu_seconds / self.seconds if self.seconds > 0 else 0.0

    def positions(self) -> tuple[np.ndarray, np.ndarray]:
        """(ids (n,) int64, positions (n, 2) float64) of the agents still in the simulation."""
        agents = list(self.sim.agents())
        return (np.array([a.id for a in agents], np.int64),
                np.array([a.position for a in agents], np.float64).reshape(-1, 2))

    @property
    def step_ms(self) -> float:
        return self.seconds * 1e3 / max(self.steps, 1)
