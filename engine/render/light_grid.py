"""The light grid: point lights binned in an XZ grid by range, shared by the crowd gather and the city draw.

:class:`LightBins` files every light's index under each grid cell its
range disc reaches (numba, two passes: counts, then a prefix sum and the
fill). The cell is half the median finite range (at least 0.5 m,
coarsened until there are at most :data:`MAX_BINS` cells) over the box
the discs cover; lights of infinite range are kept apart (``unbounded``,
they reach everyone) and lights of range 0 are left out (their attenuation
is below the cutoff everywhere). The rows are stored relative to the
lights' mean position (float64 first) so float32 maths stays exact far from
the world origin. The crowd gather (``systems/point_lights``) reads a cell
per agent; the city draw uploads the same cells as its light-index tiles
(``engine/render/lighting_gpu.py``), as in tiled forward shading.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from engine.render.lights import PointLights

MAX_BINS = 1 << 20


class BinnedLights(NamedTuple):
    """A :class:`LightBins` as the crowd gather's kernel takes it (read-only; the rule of
    :class:`engine.city.walls.WallGrid`): the rows ``packed`` (m, 16) float32 relative to ``origin`` (3,)
    float64; cell c = i * nx + j (of ``cell`` m from (x0, z0), relative to the origin too) lists the lights
    ``binned[starts[c]:starts[c + 1]]``; ``unbounded`` the rows of infinite range."""

    origin: np.ndarray
    packed: np.ndarray
    starts: np.ndarray
    binned: np.ndarray
    x0: float
    z0: float
    cell: float
    nx: int
    nz: int
    unbounded: np.ndarray


@nb.njit(cache=True)
def bin_lights(packed, rows, x0, z0, cell, nx, nz):
    """``(starts, binned)``: the indices of lights ``rows`` whose range disc reaches each cell, cell by cell.

    packed : (m, 16) float32, rows as PointLights.packed (position 0:3, range 3);
    rows : (k,) int32 lights to bin, each of finite range. starts :
    (nx * nz + 1,) int64 offsets into binned : (total,) int32 light indices.
    """
    counts = np.zeros(nx * nz, np.int64)
    starts = np.zeros(nx * nz + 1, np.int64)
    binned = np.zeros(0, np.int32)
    for pass_ in range(2):
        if pass_ == 1:
            for c in range(nx * nz):
                starts[c + 1] = starts[c] + counts[c]
            binned = np.zeros(starts[nx * nz], np.int32)
            counts[:] = 0
        for k in rows:
            x, z, r = np.float64(packed[k, 0]), np.float64(packed[k, 2]), np.float64(packed[k, 3])
            j0 = max(int(math.floor((x - r - x0) / cell)), 0)
            j1 = min(int(math.floor((x + r - x0) / cell)), nx - 1)
            i0 = max(int(math.floor((z - r - z0) / cell)), 0)
            i1 = min(int(math.floor((z + r - z0) / cell)), nz - 1)
            for i in range(i0, i1 + 1):
                for j in range(j0, j1 + 1):
                    # nearest point of the cell to the light: the disc reaches the cell if it is within r
                    cx = min(max(x, x0 + j * cell), x0 + (j + 1) * cell)
                    cz = min(max(z, z0 + i * cell), z0 + (i + 1) * cell)
                    if (cx - x) ** 2 + (cz - z) ** 2 > r * r:
                        continue
                    c = i * nx + j
                    if pass_ == 1:
                        binned[starts[c] + counts[c]] = k
                    counts[c] += 1
    return starts, binned


class LightBins:
    """One frame's lights binned in an XZ grid (see the module docstring): built from a PointLights.

    ``packed`` holds the rows relative to ``origin`` (float64: the lights'
    mean, so float32 positions stay exact far from the world origin); the
    grid corner ``x0, z0`` is relative to it too.
    """

    def __init__(self, lights: PointLights) -> None:
        self.origin = lights.position.mean(axis=0) if lights.count else np.zeros(3)
        self.packed = lights.packed(self.origin)
        finite = lights.range < np.finfo(np.float32).max
        self.unbounded = np.flatnonzero(~finite).astype(np.int32)
        rows = np.flatnonzero(finite & (lights.range > 0))
        self.x0 = self.z0 = 0.0
        self.cell, self.nx, self.nz = 1.0, 1, 1
        self.starts, self.binned = np.zeros(2, np.int64), np.zeros(0, np.int32)
        if len(rows) == 0:
            return
        r = lights.range[rows]
        xz = self.packed[rows][:, [0, 2]]
        lo, hi = (xz - r[:, None]).min(axis=0), (xz + r[:, None]).max(axis=0)
        cell = max(0.5 * float(np.median(r)), 0.5)
        while np.prod(np.ceil((hi - lo) / cell) + 1) > MAX_BINS:
            cell *= 2.0
        self.x0, self.z0, self.cell = float(lo[0]), float(lo[1]), cell
        self.nx, self.nz = (int(v) for v in np.ceil((hi - lo) / cell) + 1)
        self.starts, self.binned = bin_lights(self.packed, rows.astype(np.int32), self.x0, self.z0, cell, self.nx,
                                              self.nz)

    @property
    def per_cell(self) -> np.ndarray:
        return np.diff(self.starts)

    @property
    def kernel(self) -> BinnedLights:
        """The bins as the crowd gather's kernel takes them."""
        return BinnedLights(self.origin, self.packed, self.starts, self.binned, float(self.x0), float(self.z0),
                            float(self.cell), int(self.nx), int(self.nz), self.unbounded)


class LightGrid:
    """The world's current LightBins (a resource), rebuilt by :meth:`update` when the lights changed."""

    def __init__(self) -> None:
        self.bins = LightBins(PointLights())
        self.version = -1  # the PointLights.version binned
        self.lights_id = 0

    def update(self, lights: PointLights) -> bool:
        """Bin ``lights`` again if they changed since the last call; return whether it did."""
        if lights.version == self.version and id(lights) == self.lights_id:
            return False
        self.bins = LightBins(lights)
        self.version, self.lights_id = lights.version, id(lights)
        return True
