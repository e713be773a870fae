"""Spatial sort: keep agent rows in the order of their grid cells.

Every ``every`` steps the rows are reordered by the row-major index of the
cell each agent stands in (tiles of ``tile`` cells, rows within a tile),
so agents near each other in the city are near each other in memory and
the navigation kernels' lookups (heightmap, flow field, collision grid)
hit the cache. Ids and values move together; nothing else changes, except
the order in which the inter-collision sweep meets agents.
"""

from __future__ import annotations

import numpy as np

from engine.city.heightmap import Heightmap
from engine.errors import InvalidValueError
from engine.system import Phase, System


class SpatialSort(System):
    """Reorder agent rows by city tile every few steps."""

    phase = Phase.SIMULATE
    reads = ("position",)
    needs = (Heightmap,)

    def __init__(self, every: int = 16, tile: float = 8.0) -> None:
        if every < 1 or not tile > 0:
            raise InvalidValueError(f"SpatialSort needs every >= 1 and tile > 0, got {every}, {tile}")
        self.every, self.tile = int(every), float(tile)

    def run_if(self) -> bool:
        return self.world.agents.count > 1 and self.world.frame % self.every == 0

    def run(self, dt: float) -> None:
        agents, hm = self.world.agents, self.world.resource(Heightmap)
        p = agents["position"]
        ti = np.floor((p[:, 2] - hm.z0) / self.tile).astype(np.int64)
        tj = np.floor((p[:, 0] - hm.x0) / self.tile).astype(np.int64)
        key = (ti - ti.min()) * (int(tj.max() - tj.min()) + 1) + (tj - tj.min())
        order = np.argsort(key, kind="stable")
        if not (order[1:] > order[:-1]).all():
            agents.permute(order)
