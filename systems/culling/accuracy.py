"""False culls and cull rates of the culling methods against the id-buffer truth, over probe cameras.

Two worlds with the same seed hold the same crowd in the same city: one
draws agent ids with no occlusion culling (systems/culling/truth.py), the
other runs the culler, its method switched per measurement. For each
camera both render one frame (dt 0); an agent the culler flagged OCCLUDED
that shows a pixel in the id frame is a false cull. Agents are matched by
their stable ids, not rows: the worlds step different numbers of times,
so their spatial sorts reorder the rows at different frames.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from engine.city.heightmap import Heightmap
from engine.city.model import City
from engine.render.view import Camera
from engine.world import World
from systems.culling.system import CullingPlugin, CullingSettings
from systems.culling.truth import AgentIdPlugin, visible_rows
from systems.impostor_select.kernels import OCCLUDED
from systems.navigation import NavigationPlugin
from systems.rendering import RenderPlugin, main_view


@dataclass
class Tally:
    """Sums over cameras: agents in the frustum, occluded by the culler, false culls, and truly visible."""

    in_frustum: int = 0
    occluded: int = 0
    false_culls: int = 0
    visible: int = 0
    cameras: int = 0
    worst: list = field(default_factory=list)  # (camera index, false culls) where any

    @property
    def culled_frac(self) -> float:
        return self.occluded / self.in_frustum if self.in_frustum else 0.0

    @property
    def hidden_frac(self) -> float:
        """The share of agents in the frustum that show no pixel: what a perfect culler could remove."""
        return 1.0 - self.visible / self.in_frustum if self.in_frustum else 0.0


class CullingProbe:
    """The truth world and the culling world for ``city`` with ``agents`` agents (see the module docstring)."""

    def __init__(self, city: City, agents: int, width: int = 320, height: int = 240, seed: int = 0,
                 settings: CullingSettings | None = None, progress: bool = False) -> None:
        self.truth = self._world(city, agents, width, height, seed, ids=True, settings=None, progress=progress)
        self.settings = settings or CullingSettings(adaptive=False)
        self.cull = self._world(city, agents, width, height, seed, ids=False, settings=self.settings,
                                progress=progress)

    @staticmethod
    def _world(city, agents, width, height, seed, ids, settings, progress) -> World:
        world = World(seed=seed, capacity=max(agents, 1))
        navigation = NavigationPlugin(city=city)
        world.add_plugin(navigation)
        render = RenderPlugin(width=width, height=height, progress=progress)
        world.add_plugin(render)
        if ids:
            world.add_plugin(AgentIdPlugin())
        else:
            world.add_plugin(CullingPlugin(settings))
        if agents:
            navigation.spawn(world, agents)
            render.paint(world)
        world.finalize()
        return world

    @property
    def heightmap(self) -> Heightmap:
        return self.cull.resource(Heightmap)

    def close(self) -> None:
        """Close both worlds (and free their GPU resources)."""
        self.truth.close()
        self.cull.close()

    def __enter__(self) -> CullingProbe:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def measure(self, cameras: list[Camera], methods: tuple[str, ...]) -> dict[str, Tally]:
        """Tallies per method over ``cameras``."""
        out = {m: Tally() for m in methods}
        for k, cam in enumerate(cameras):
            for world in (self.truth, self.cull):
                c = main_view(world).camera
                c.eye, c.target = cam.eye.copy(), cam.target.copy()
            seen_ids = self.truth.agents.ids[visible_rows(self.truth)]
            for method in methods:
                self.settings.method = method
                self.cull.step(0.0)
                d = main_view(self.cull).draw
                kind = d.kind[: self.cull.agents.count]
                shown = np.zeros(len(kind), bool)
                shown[self.cull.agents.rows_of(seen_ids)] = True
                occluded = kind == OCCLUDED
                in_frustum = occluded | (kind >= 0)
                t = out[method]
                false = int(np.count_nonzero(occluded & shown))
                t.in_frustum += int(in_frustum.sum())
                t.occluded += int(occluded.sum())
                t.false_culls += false
                t.visible += int(np.count_nonzero(shown & in_frustum))
                t.cameras += 1
                if false:
                    t.worst.append((k, false))
        return out
