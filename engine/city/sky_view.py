"""The ambient intensity map: the sky-view factor of the city's top surface, computed from the heightmap.

The thesis baked a 512x512 ambient map in a modelling tool; here it is
computed. For a horizontal surface the cosine-weighted fraction of the sky
hemisphere left visible by a horizon of elevation ``h(phi)`` is

    V = 1/(2 pi) * integral over phi of cos^2 h(phi)

(1 in the open, ``1/sqrt(1 + (2H/W)^2)`` on the floor of an infinite
canyon). :func:`sky_view_factor` takes ``directions`` azimuths; for each it
walks every grid line along the azimuth once, keeping the upper convex
hull of the (distance, height) profile behind the walk: when a cell is added
to the hull, its neighbour on the hull is the cell's horizon (the tangent
point), so each direction costs time linear in the cells (Timonen and
Westerholm's line sweep). Lines are sheared grid lines: along the major axis
one cell a step, each cell of the map on exactly one line per direction, so
lines write disjoint cells and run in parallel. The horizon is clamped at
the horizontal (a roof sees no sky below it). Outside the map nothing
occludes. :func:`sky_view_reference` finds each horizon by plain scanning of the
same lines (slow, the kernel's test reference); :func:`sky_view_of_prisms`
casts rays on the building prisms themselves, with no grid (the independent
truth the tests and the lighting benchmark compare with, beside the exact
canyon and wall values).

:class:`AmbientMap` holds the result with the heightmap's grid;
:func:`cached_ambient_map` keeps it in the cache folder, keyed by the
heightmap's content.
"""

from __future__ import annotations

import hashlib
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numba as nb
import numpy as np
from tqdm import tqdm

from engine.atomic import atomic_write
from engine.city.heightmap import Heightmap
from engine.errors import InvalidValueError

DIRECTIONS = 16
OPEN_SKY = 1.0  # the value outside the map and over open ground
VERSION = 1  # of the computation: part of the cache key
PROGRESS_CELLS = 1 << 22


@nb.njit(cache=True, parallel=True)
def _sweep(heights, out, cell, step_along, step_across, weight):
    """Add ``weight * cos^2(horizon)`` to ``out`` for one azimuth, major axis along the columns.

    heights, out : (n_across, n_along) float32 / float64; the walk goes
    along axis 1 one column a step in the direction ``step_along`` (+1 or
    -1, the direction whose horizon is wanted is the opposite one: the cells
    already walked lie ahead); the line's row moves ``step_across`` (|.| <= 1)
    rows a column. Each cell lies on exactly one line.
    """
    n_across, n_along = heights.shape
    spread = int(math.ceil(abs(step_across) * n_along)) + 1
    columns = np.arange(n_along) if step_along > 0 else np.arange(n_along - 1, -1, -1)
    distance = cell * math.sqrt(1.0 + step_across * step_across)  # metres between consecutive cells of a line
    lines = n_across + 2 * spread
    for line in nb.prange(lines):
        start = line - spread  # row of the line at walk step 0
        hull_s = np.empty(n_along, np.float64)
        hull_h = np.empty(n_along, np.float64)
        top = -1
        for k in range(n_along):
            row = int(math.floor(start + step_across * k + 0.5))
            if row < 0 or row >= n_across:
                continue
            col = columns[k]
            s, h = k * distance, np.float64(heights[row, col])
            # drop hull points under the segment from the one before them to this cell
            while top >= 1 and (hull_h[top] - hull_h[top - 1]) * (s - hull_s[top - 1]) <= \
                    (h - hull_h[top - 1]) * (hull_s[top] - hull_s[top - 1]):
                top -= 1
            tangent = 0.0
            if top >= 0:
                tangent = max((hull_h[top] - h) / (s - hull_s[top]), 0.0)
            out[row, col] += weight / (1.0 + tangent * tangent)
            top += 1
            hull_s[top], hull_h[top] = s, h



def azimuths(directions: int) -> np.ndarray:
    """The ``directions`` azimuths (radians from +X towards +Z), offset half a step from the axes."""
    return (np.arange(directions) + 0.5) * (2.0 * np.pi / directions)


def sky_view_factor(hm: Heightmap, directions: int = DIRECTIONS, progress: bool = False) -> np.ndarray:
    """Sky-view factor (nz, nx) float32 in [0, 1] of every heightmap cell (see the module docstring).

    ``progress``: a progress bar over the directions for maps of more than
    PROGRESS_CELLS cells (the time grows with the cells: table 3 of
    ``python -m benchmarks.lighting``).
    """
    if int(directions) != directions or directions < 4:
        raise InvalidValueError(f"sky-view directions must be an integer >= 4, got {directions}")
    heights = np.ascontiguousarray(hm.heights, np.float32)
    if not np.isfinite(heights).all():
        raise InvalidValueError("the heightmap has non-finite heights; the sky-view factor needs finite ones")
    out = np.zeros(heights.shape, np.float64)
    transposed, out_t = np.ascontiguousarray(heights.T), np.zeros(heights.shape[::-1], np.float64)
    weight = 1.0 / directions
    shown = progress and heights.size > PROGRESS_CELLS
    for phi in tqdm(azimuths(int(directions)), desc="ambient map", unit="direction", disable=not shown, leave=False):
        dx, dz = math.cos(phi), math.sin(phi)  # looking towards (dx, dz): walk the other way
        if abs(dx) >= abs(dz):  # columns (x) are the major axis
            _sweep(heights, out, hm.cell, -1 if dx > 0 else 1, dz / abs(dx), weight)
        else:
            _sweep(transposed, out_t, hm.cell, -1 if dz > 0 else 1, dx / abs(dz), weight)
    out += out_t.T
    return np.clip(out, 0.0, 1.0).astype(np.float32)


def sky_view_reference(hm: Heightmap, directions: int = DIRECTIONS) -> np.ndarray:
    """Slow reference of :func:`sky_view_factor`: the same sheared lines, each cell's horizon the highest
    elevation over every cell ahead of it on its line, found by plain scanning (quadratic), not by the hull."""
    heights = hm.heights.astype(np.float64)
    out = np.zeros(heights.shape)
    for phi in azimuths(directions):
        dx, dz = math.cos(phi), math.sin(phi)
        major_x = abs(dx) >= abs(dz)
        h = heights if major_x else heights.T
        n_across, n_along = h.shape
        walk = -1 if (dx if major_x else dz) > 0 else 1
        across = (dz / abs(dx)) if major_x else (dx / abs(dz))
        distance = hm.cell * math.sqrt(1 + across * across)
        result = np.zeros_like(h)
        spread = int(math.ceil(abs(across) * n_along)) + 1
        for start in range(-spread, n_across + spread):
            line = []  # (walk step, row, column) of the cells on this line, in walk order
            for k in range(n_along):
                row = int(math.floor(start + across * k + 0.5))
                if 0 <= row < n_across:
                    line.append((k, row, k if walk > 0 else n_along - 1 - k))
            for a, (k, row, col) in enumerate(line):
                best = max([(h[r, c] - h[row, col]) / ((k - q) * distance) for q, r, c in line[:a]], default=0.0)
                result[row, col] = 1.0 / (1.0 + max(best, 0.0) ** 2)
        out += (result if major_x else result.T) / directions
    return out.astype(np.float32)


def sky_view_of_prisms(footprints: list[np.ndarray], heights: np.ndarray, points: np.ndarray,
                       azimuth_count: int = 720, ground: float = 0.0) -> np.ndarray:
    """Independent truth: the sky-view factor at ground points (k, 2) among extruded footprints, by rays.

    For each of ``azimuth_count`` azimuths the exact horizon is the highest
    ``height / distance`` over every crossing of the horizontal ray with a
    footprint edge (the prism's wall there), so no grid is involved; the
    factor is the mean of ``cos^2`` of the horizon over the azimuths.
    """
    points = np.asarray(points, np.float64).reshape(-1, 2)
    phi = (np.arange(azimuth_count) + 0.5) * (2 * np.pi / azimuth_count)
    direction = np.stack([np.cos(phi), np.sin(phi)], axis=1)  # (A, 2)
    best = np.zeros((len(points), azimuth_count))
    for ring, height in zip(footprints, np.asarray(heights, np.float64)):
        a = np.asarray(ring, np.float64)
        b = np.roll(a, -1, axis=0)
        edge = b - a  # (E, 2)
        for k, p in enumerate(points):
            # p + t d = a + u e  ->  solve for t (distance) and u (along the edge) per (azimuth, edge)
            w = a - p  # (E, 2)
            denom = direction[:, None, 0] * edge[None, :, 1] - direction[:, None, 1] * edge[None, :, 0]  # (A, E)
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (w[None, :, 0] * edge[None, :, 1] - w[None, :, 1] * edge[None, :, 0]) / denom
                u = (w[None, :, 0] * direction[:, None, 1] - w[None, :, 1] * direction[:, None, 0]) / denom
            hit = (np.abs(denom) > 1e-12) & (t > 1e-9) & (u >= 0) & (u <= 1)
            tangent = np.where(hit, (height - ground) / np.where(hit, t, 1.0), 0.0).max(axis=1)
            best[k] = np.maximum(best[k], tangent)
    return (1.0 / (1.0 + best ** 2)).mean(axis=1)


@dataclass
class AmbientMap:
    """Sky-view factor ``values`` (nz, nx) float32 on the grid of the heightmap ``heights`` it was made from.

    ``heights`` (the same grid) lets the lookup weigh only the cells at the
    height of the point asked about, so an agent on a roof edge reads the
    roof, not the street below it.
    """

    values: np.ndarray
    heights: np.ndarray
    x0: float
    z0: float
    cell: float
    directions: int = DIRECTIONS

    def __post_init__(self) -> None:
        self.values = np.ascontiguousarray(self.values, np.float32)
        self.heights = np.ascontiguousarray(self.heights, np.float32)
        if self.values.shape != self.heights.shape or self.values.ndim != 2:
            raise InvalidValueError(f"ambient map values {self.values.shape} and heights {self.heights.shape} "
                                    f"must be the same (nz, nx) grid")
        if not (np.isfinite(self.values).all() and self.values.min(initial=0) >= 0 and self.values.max(initial=0) <= 1):
            raise InvalidValueError("ambient map values must be finite and in [0, 1]")

    @classmethod
    def from_heightmap(cls, hm: Heightmap, directions: int = DIRECTIONS, progress: bool = False) -> "AmbientMap":
        return cls(sky_view_factor(hm, directions, progress), hm.heights, hm.x0, hm.z0, hm.cell, directions)

    @property
    def shape(self) -> tuple[int, int]:
        return self.values.shape


def content_key(hm: Heightmap, directions: int) -> str:
    digest = hashlib.sha256(np.ascontiguousarray(hm.heights, np.float32).tobytes())
    digest.update(repr((hm.x0, hm.z0, hm.cell, hm.shape, int(directions), VERSION)).encode())
    return digest.hexdigest()[:24]


def cached_ambient_map(hm: Heightmap, directions: int = DIRECTIONS, folder: str | os.PathLike | None = None,
                       progress: bool = True) -> AmbientMap:
    """The heightmap's ambient map from the cache folder (computed and stored on a miss or a bad file)."""
    from engine.paths import cache_dir

    path = Path(folder or cache_dir()) / f"ambient-{content_key(hm, directions)}.npy"
    if path.exists():
        try:
            values = np.load(path, allow_pickle=False)
            return AmbientMap(values, hm.heights, hm.x0, hm.z0, hm.cell, directions)
        except (OSError, ValueError, InvalidValueError):
            pass  # unusable: computed again and replaced below
    result = AmbientMap.from_heightmap(hm, directions, progress)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path) as handle:
        np.save(handle, result.values, allow_pickle=False)
    return result
