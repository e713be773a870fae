"""The shadow height map (METHOD.md section 6): how high the buildings' shadow reaches over every cell.

For a sun direction, cell (i, j) holds the absolute height of the top of
the shadow volume over its centre: a point at height y there is in the
buildings' shadow exactly when ``y < S[i, j]``. Over lit ground and lit
roofs S is the surface itself (the heightmap), so ``S >= heights``
everywhere. Built two ways, which agree within the tolerance of
:func:`agreement` (tested):

- :func:`sweep_shadow_heights`, on the CPU: along each grid line running away
  from the sun (sheared lines, one cell a step along the major axis, as in
  the sky-view sweep), ``S_k = max(h_k, S_(k-1) - d tan(elevation))``, d the
  step's length: linear in the cells, lines in parallel (numba). The lines
  are digital lines, so a shadow edge may sit up to one cell across from
  where the exact ray puts it; along an axis and at 45 degrees the lines are
  exact.
- :func:`render_shadow_heights`, the thesis' way: the city's triangles and
  their shadow volumes (each edge swept away from the sun until it is below
  the ground or past the map) drawn top-down with an orthographic camera,
  the highest surface read back from the depth buffer. It works from the
  city mesh, not the heightmap, so it also serves mesh cities.

:func:`shadow_top_of_prisms` is the independent truth on the exact
footprint prisms (no grid): the tests and ``benchmarks.shadows`` measure
both builds and the coverage against it.

Hard cases, defined: the sun at the zenith casts nothing (S = heights); at
or below the horizon the sweep runs level (tan 0), so every shadow runs to
the map's edge, clamped there, never inf (below the horizon the direct light
is zero anyway: Sunlight.direct); outside the map nothing casts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import moderngl
import numba as nb
import numpy as np

from engine.city.heightmap import Heightmap, points_in_polygon, render_top_down
from engine.city.model import City
from engine.errors import InvalidValueError

ZENITH = 1e-6  # horizontal length of the sun's unit direction below which it is overhead (no shadows cast)


def sun_slope(sun: np.ndarray) -> tuple[float, float, float]:
    """(ux, uz, tan) of a direction towards the sun: unit horizontal direction and the elevation's tangent.

    Overhead (horizontal part < ZENITH): (0, 0, inf). At or below the horizon tan is 0 (see the module docstring).
    """
    d = np.asarray(sun, np.float64).reshape(3)
    if not np.isfinite(d).all() or not np.linalg.norm(d) > 0:
        raise InvalidValueError(f"sun direction {sun} must be finite and non-zero")
    d = d / np.linalg.norm(d)
    flat = math.hypot(d[0], d[2])
    if flat < ZENITH:
        return 0.0, 0.0, math.inf
    return d[0] / flat, d[2] / flat, max(d[1], 0.0) / flat


@dataclass
class ShadowHeightMap:
    """Shadow-top heights (nz, nx) float32 on a heightmap's grid, for the sun direction ``sun``."""

    heights: np.ndarray
    x0: float
    z0: float
    cell: float
    sun: np.ndarray

    def __post_init__(self) -> None:
        self.heights = np.ascontiguousarray(self.heights, dtype=np.float32)
        self.sun = np.asarray(self.sun, np.float64).reshape(3)
        if self.heights.ndim != 2 or min(self.heights.shape) < 1 or not np.isfinite(self.heights).all():
            raise InvalidValueError(f"shadow heights must be a finite non-empty (nz, nx) array, got "
                                    f"{self.heights.shape}")
        if not (math.isfinite(self.cell) and self.cell > 0):
            raise InvalidValueError(f"shadow height map cell must be > 0 m, got {self.cell}")

    def matches(self, hm: Heightmap) -> bool:
        """Whether this map lies on ``hm``'s grid (the coverage kernel reads both at the same indices)."""
        return self.shape == hm.shape and (self.x0, self.z0, self.cell) == (hm.x0, hm.z0, hm.cell)

    @property
    def shape(self) -> tuple[int, int]:
        return self.heights.shape


@nb.njit(cache=True, parallel=True)
def _sweep(heights, out, step_along, step_across, drop):
    """``out`` = shadow tops of one major axis (columns): lines walked away from the sun.

    heights, out : (n_across, n_along) float32; the walk takes one column
    a step in ``step_along`` (+1 / -1) and ``step_across`` rows; ``drop``
    is how far the shadow sinks in one step (m). Each cell lies on exactly
    one line, so lines write disjoint cells.
    """
    n_across, n_along = heights.shape
    spread = int(math.ceil(abs(step_across) * n_along)) + 1
    for line in nb.prange(n_across + 2 * spread):
        start = line - spread
        top = -np.inf
        for k in range(n_along):
            row = int(math.floor(start + step_across * k + 0.5))
            if row < 0 or row >= n_across:
                continue
            col = k if step_along > 0 else n_along - 1 - k
            h = heights[row, col]
            top = max(h, top - drop)
            out[row, col] = top


def sweep_shadow_heights(hm: Heightmap, sun: np.ndarray) -> ShadowHeightMap:
    """CPU build (see the module docstring)."""
    heights = np.ascontiguousarray(hm.heights, np.float32)
    if not np.isfinite(heights).all():
        raise InvalidValueError("the heightmap has non-finite heights; the shadow height map needs finite ones")
    ux, uz, tan = sun_slope(sun)
    if math.isinf(tan):
        return ShadowHeightMap(heights.copy(), hm.x0, hm.z0, hm.cell, np.asarray(sun, np.float64))
    if abs(ux) >= abs(uz):  # walk along x, away from the sun: x steps -sign(ux), z steps -uz/|ux|
        out = np.empty_like(heights)
        across = -uz / abs(ux)
        _sweep(heights, out, -1 if ux > 0 else 1, across, np.float32(hm.cell * math.hypot(1.0, across) * tan))
    else:
        transposed, out_t = np.ascontiguousarray(heights.T), np.empty(heights.shape[::-1], np.float32)
        across = -ux / abs(uz)
        _sweep(transposed, out_t, -1 if uz > 0 else 1, across, np.float32(hm.cell * math.hypot(1.0, across) * tan))
        out = np.ascontiguousarray(out_t.T)
    return ShadowHeightMap(out, hm.x0, hm.z0, hm.cell, np.asarray(sun, np.float64))


def shadow_volume_mesh(vertices: np.ndarray, faces: np.ndarray, sun: np.ndarray,
                       reach: float) -> tuple[np.ndarray, np.ndarray]:
    """The triangles and, for each of their edges, the quad it sweeps away from the sun over ``reach`` m.

    The top surface of these is the top of the shadow volume. ``reach``: how
    far along -sun (unit) the sweep goes (enough to leave the map or go below
    the ground). Returns (vertices (V, 3), faces (F, 3)).
    """
    d = np.asarray(sun, np.float64) / np.linalg.norm(sun)
    tri = np.asarray(vertices, np.float64)[np.asarray(faces)]  # (T, 3, 3)
    a, b = tri, np.roll(tri, -1, axis=1)  # the three edges a -> b of each triangle
    offset = -d * reach
    quads = np.stack([a, b, b + offset, a + offset], axis=2).reshape(-1, 4, 3)  # (3T, 4, 3)
    out_vertices = np.concatenate([tri.reshape(-1, 3), quads.reshape(-1, 3)])
    base = 3 * len(tri) + 4 * np.arange(len(quads))[:, None]
    quad_faces = np.concatenate([base + [0, 1, 2], base + [0, 2, 3]])
    return out_vertices, np.concatenate([np.arange(3 * len(tri)).reshape(-1, 3), quad_faces])


def render_shadow_heights(city: City, hm: Heightmap, sun: np.ndarray,
                          ctx: moderngl.Context | None = None) -> ShadowHeightMap:
    """GPU build on ``hm``'s grid from the city mesh (see the module docstring)."""
    ux, uz, tan = sun_slope(sun)
    mesh = city.mesh()
    vertices, faces = np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces)
    y_lo = min(0.0, float(vertices[:, 1].min()))
    y_hi = float(vertices[:, 1].max()) + 1.0
    if not math.isinf(tan):
        nz, nx = hm.shape
        across = math.hypot(nx * hm.cell, nz * hm.cell) + 2.0 * hm.cell  # past the map from anywhere on it
        d = np.asarray(sun, np.float64) / np.linalg.norm(sun)
        flat = math.hypot(d[0], d[2])
        down = (y_hi - y_lo) / max(d[1], 0.0) if d[1] > 0 else math.inf
        vertices, faces = shadow_volume_mesh(vertices, faces, sun, min(down, across / flat))
    heights = render_top_down(vertices, faces, hm.x0, hm.z0, hm.cell, hm.shape, (y_lo, y_hi), ctx)
    return ShadowHeightMap(heights.astype(np.float32), hm.x0, hm.z0, hm.cell, np.asarray(sun, np.float64))


def agreement(cpu: ShadowHeightMap, gpu: ShadowHeightMap) -> tuple[float, float]:
    """(share of cells within ``tan * 1.5 cell + 2 cm``, mean |difference| m) of two builds on one grid.

    The tolerance is what one digital-line step across (and the heightmap's
    half-cell footprint sampling) can move a shadow edge by.
    """
    _, _, tan = sun_slope(cpu.sun)
    tolerance = (0.0 if math.isinf(tan) else tan * 1.5 * cpu.cell) + 0.02
    difference = np.abs(cpu.heights.astype(np.float64) - gpu.heights)
    return float((difference <= tolerance).mean()), float(difference.mean())


def shadow_top_of_prisms(footprints: list[np.ndarray], heights: np.ndarray, points: np.ndarray,
                         sun: np.ndarray, ground: float = 0.0) -> np.ndarray:
    """Independent truth: the shadow top over points (k, 2) among the exact extruded footprints.

    For each prism, the horizontal ray from the point towards the sun first
    meets its footprint at distance t (0 inside it); the prism shadows the
    point's vertical up to ``height - t tan(elevation)``. The result is the
    highest over the prisms, and at least ``ground``.
    """
    points = np.asarray(points, np.float64).reshape(-1, 2)
    ux, uz, tan = sun_slope(sun)
    out = np.full(len(points), float(ground))
    for ring, height in zip(footprints, np.asarray(heights, np.float64)):
        ring = np.asarray(ring, np.float64)
        inside = points_in_polygon(points[:, 0], points[:, 1], ring)
        out[inside] = np.maximum(out[inside], height)
        if math.isinf(tan):
            continue
        a, edge = ring, np.roll(ring, -1, axis=0) - ring  # (E, 2)
        w = a[None, :, :] - points[:, None, :]  # (k, E, 2)
        denom = ux * edge[:, 1] - uz * edge[:, 0]  # (E,)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (w[..., 0] * edge[:, 1] - w[..., 1] * edge[:, 0]) / denom
            u = (w[..., 0] * uz - w[..., 1] * ux) / denom
        hit = (np.abs(denom) > 1e-12) & (t >= 0) & (u >= 0) & (u <= 1)
        first = np.where(hit, t, np.inf).min(axis=1)
        reached = np.isfinite(first) & ~inside
        out[reached] = np.maximum(out[reached], height - first[reached] * tan)
    return out


def coverage_of_prisms(footprints: list[np.ndarray], heights: np.ndarray, position: np.ndarray, body: float,
                       sun: np.ndarray, spacing: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Truth of the coverage: (shadowed fraction (n,), exact shadow top (n,) m) of agents standing at ``position``.

    Points every ``spacing`` m up each agent's vertical axis (from the feet
    to ``body`` m over them, at the middles of the intervals) are tested
    against the exact prisms: a point is shadowed below the shadow top there
    (:func:`shadow_top_of_prisms`, the same as casting its ray towards the sun).
    A sun at or below the horizon shadows everything (no direct sun).
    """
    position = np.asarray(position, np.float64).reshape(-1, 3)
    top = shadow_top_of_prisms(footprints, heights, position[:, [0, 2]], sun)
    if np.asarray(sun, np.float64)[1] <= 0:
        return np.ones(len(position)), np.full(len(position), np.inf)
    samples = (np.arange(int(round(body / spacing))) + 0.5) * spacing
    fraction = (position[:, 1, None] + samples[None, :] < top[:, None]).mean(axis=1)
    return fraction, top
