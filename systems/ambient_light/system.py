"""AmbientLookup: each agent's sky-view factor from the city's ambient map, into the ``ambient`` column.

The map (:class:`engine.city.sky_view.AmbientMap`) is the cosine-weighted
visible sky of the heightmap's surface; the draw scales the sky ambient by
the column, and the city's ground and walls read the same map, so an agent
and the street under it darken together. See kernels.py for the lookup.
"""

from __future__ import annotations

from components.lighting import AMBIENT
from engine.city.heightmap import LevelMap
from engine.city.sky_view import OPEN_SKY, AmbientMap
from engine.system import Phase, System
from systems.ambient_light.kernels import lookup_ambient

HEIGHT_TOLERANCE = 0.5  # m: cells within this of the agent's height count as its level (steps, platforms)


class AmbientLookup(System):
    """Fill ``ambient`` from the AmbientMap at every agent's feet (bilinear among the cells at its height)."""

    phase = Phase.SAMPLE
    reads = ("position",)
    writes = (AMBIENT.name,)
    needs = (AmbientMap,)

    def run_if(self) -> bool:
        return self.world.agents.count > 0

    def run(self, dt: float) -> None:
        agents, m = self.world.agents, self.world.resource(AmbientMap)
        lookup_ambient(agents["position"], LevelMap(m.values, m.heights, float(m.x0), float(m.z0), float(m.cell)),
                       HEIGHT_TOLERANCE, OPEN_SKY, agents["ambient"])
