"""How right the shipped coverage is: agents spawned over a city, against rays on its exact prisms.

Used by the tests and by ``benchmarks.shadows`` (one measurement, two users).
"""

from __future__ import annotations

import numpy as np

from engine.city.model import City
from engine.city.shadow_height import coverage_of_prisms
from engine.render.lighting import Sunlight
from engine.render.shadow_gpu import ShadowSettings
from engine.world import World
from systems.navigation import NavigationPlugin
from systems.shadow_coverage.system import classes
from systems.shadows import ShadowPlugin


def coverage_accuracy(city: City, sun: np.ndarray, agents: int, cell: float = 0.5, seed: int = 1,
                      body: float = 1.75, steps: int = 300, builder: str = "cpu") -> dict[str, float]:
    """``coverage_error`` (mean |covered fraction - truth|), ``misclassified_frac`` (uncovered / partial / full),
    ``shadow_line_cm`` (mean over the truly partial agents), ``partial_frac`` and ``partial_agents``, for
    ``agents`` spawned by the navigation plugin on a heightmap of ``cell`` m (thesis mode; ``builder``: the
    height map's CPU sweep or GPU shadow volumes),
    after ``steps`` steps of 1/30 s (the default 10 s: the crowd has left its uniform spawn for the streets and
    the walls, where shadow edges are)."""
    world = World(seed=seed, capacity=max(agents, 1))
    try:
        navigation = NavigationPlugin(city=city, cell=cell)
        world.add_plugin(navigation)
        world.insert(Sunlight(direction=sun))
        world.add_plugin(ShadowPlugin(ShadowSettings(mode="thesis"), builder=builder))
        navigation.spawn(world, agents)
        world.finalize()
        for _ in range(steps):
            world.step(1 / 30)
        world.step(0.0)
        p = world.agents["position"].astype(np.float64)
        truth, top = coverage_of_prisms(city.footprints, city.heights, p, body, sun)
        got = world.agents["shadow"]
        partial = classes(truth) == 1
        line = np.abs(got[partial, 1] + p[partial, 1] - top[partial]).mean() * 100 if partial.any() else 0.0
        return {"coverage_error": float(np.abs(got[:, 0] - truth).mean()),
                "misclassified_frac": float((classes(got[:, 0]) != classes(truth)).mean()),
                "shadow_line_cm": float(line), "partial_frac": float(partial.mean()),
                "partial_agents": int(partial.sum())}
    finally:
        world.close()
