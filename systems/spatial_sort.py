"""Spatial sort: keep agent rows in the order of their city tiles.

Every ``every`` steps the rows are reordered by the row-major index of the
tile (``tile`` metres a side) each agent stands in, with a counting sort
(stable, O(n + tiles)), so agents near each other in the city are near
each other in memory and the navigation kernels' lookups (heightmap, flow
field, collision grid) hit the cache. Ids and values move together;
nothing else changes, except the order in which the inter-collision sweep
meets agents.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from engine.city.heightmap import Heightmap, clamped_index
from engine.errors import InvalidValueError
from engine.system import Phase, System


@nb.njit(cache=True)
def tile_order(position, x0, z0, inv_tile, ntz, ntx, order):
    """Stable counting sort of rows by tile (row-major, clamped to the map); writes ``order`` (n,) int64.

    Returns True when the rows are already in order.
    """
    n = position.shape[0]
    keys = np.empty(n, np.int64)
    counts = np.zeros(ntz * ntx + 1, np.int64)
    for r in range(n):
        ti = clamped_index((position[r, 2] - z0) * inv_tile, ntz)
        tj = clamped_index((position[r, 0] - x0) * inv_tile, ntx)
        keys[r] = ti * ntx + tj
        counts[keys[r] + 1] += 1
    for k in range(1, counts.shape[0]):
        counts[k] += counts[k - 1]
    sorted_already = True
    for r in range(n):
        slot = counts[keys[r]]
        order[slot] = r
        counts[keys[r]] += 1
        if slot != r:
            sorted_already = False
    return sorted_already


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
        nz, nx = hm.shape
        ntz, ntx = int(np.ceil(nz * hm.cell / self.tile)), int(np.ceil(nx * hm.cell / self.tile))
        order = np.empty(agents.count, np.int64)
        if not tile_order(agents["position"], hm.x0, hm.z0, 1.0 / self.tile, ntz, ntx, order):
            agents.permute(order)
