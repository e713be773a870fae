"""The heightmap: the height of the city's top surface over a regular grid.

Cell (i, j) covers x in [x0 + j*c, x0 + (j+1)*c), z in [z0 + i*c, ...) and
holds the height at its centre. Two independent ways to make one:

- :func:`render_heightmap`, the thesis' method: draw the city mesh top-down
  with an orthographic camera (moderngl, headless) and read the depth
  buffer back;
- :func:`rasterise_footprints`, on the CPU: the highest footprint covering
  each cell centre (even-odd rule), ground 0 elsewhere.

Outside the map the height is +inf: the edge is a wall no agent crosses.
:func:`walkable_mask` marks the cells reachable from the largest ground
region through steps of at most ``max_step``; everything else (buildings,
roofs, fountains, walls) is where agents must never be.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import moderngl
import numba as nb
import numpy as np
from scipy.ndimage import distance_transform_edt

from engine.camera import gl_bytes
from engine.city.model import City
from engine.errors import InvalidValueError
from engine.gl import headless_context, read_depth

MAX_TEXTURE = 8192


class HeightGrid(NamedTuple):
    """A :class:`Heightmap` as the kernels take it (:attr:`Heightmap.grid`; read-only, the rule of
    :class:`engine.city.walls.WallGrid`)."""

    heights: np.ndarray
    x0: float
    z0: float
    cell: float


@dataclass
class Heightmap:
    """Heights (nz, nx) float32 of cells of ``cell`` metres from corner (x0, z0)."""

    heights: np.ndarray
    x0: float
    z0: float
    cell: float

    def __post_init__(self) -> None:
        self.heights = np.ascontiguousarray(self.heights, dtype=np.float32)
        if self.heights.ndim != 2 or min(self.heights.shape) < 1:
            raise InvalidValueError(f"heights must be a non-empty (nz, nx) array, got {self.heights.shape}")
        if not (math.isfinite(self.cell) and self.cell > 0):
            raise InvalidValueError(f"cell size must be > 0 m, got {self.cell}")

    @property
    def shape(self) -> tuple[int, int]:
        return self.heights.shape

    @property
    def grid(self) -> HeightGrid:
        """The heights as the kernels take them."""
        return HeightGrid(self.heights, float(self.x0), float(self.z0), float(self.cell))

    def cell_of(self, x: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Row and column indices (may fall outside the map; -1 for NaN) of points."""
        def index(v, origin):
            f = np.floor((np.asarray(v, np.float64) - origin) / self.cell)
            return np.where(np.isfinite(f), np.clip(f, -1, 2**62), -1).astype(np.int64)

        return index(z, self.z0), index(x, self.x0)

    def sample(self, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Heights (n,) float32 of the cells holding points; +inf outside the map."""
        i, j = self.cell_of(x, z)
        nz, nx = self.shape
        inside = (i >= 0) & (i < nz) & (j >= 0) & (j < nx)
        out = np.full(np.shape(i), np.inf, np.float32)
        out[inside] = self.heights[i[inside], j[inside]]
        return out

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Cell-centre coordinates: x (nx,) and z (nz,), float64."""
        nz, nx = self.shape
        return self.x0 + (np.arange(nx) + 0.5) * self.cell, self.z0 + (np.arange(nz) + 0.5) * self.cell


def grid_for(city: City, cell: float) -> tuple[int, int]:
    """Cells (nz, nx) covering the city's bounds at ``cell`` metres."""
    if not (math.isfinite(cell) and cell > 0):
        raise InvalidValueError(f"cell size must be > 0 m, got {cell}")
    w, d = city.size
    return max(1, int(math.ceil(d / cell - 1e-9))), max(1, int(math.ceil(w / cell - 1e-9)))


def rasterise_footprints(city: City, cell: float = 0.5) -> Heightmap:
    """CPU heightmap: highest footprint over each cell centre (see module docstring)."""
    nz, nx = grid_for(city, cell)
    hm = Heightmap(np.zeros((nz, nx), np.float32), float(city.bounds[0]), float(city.bounds[1]), cell)
    xs, zs = hm.centres()
    for ring, height in zip(city.footprints, city.heights):
        lo, hi = ring.min(axis=0), ring.max(axis=0)
        j0, j1 = np.searchsorted(xs, lo[0]), np.searchsorted(xs, hi[0], side="right")
        i0, i1 = np.searchsorted(zs, lo[1]), np.searchsorted(zs, hi[1], side="right")
        if j1 <= j0 or i1 <= i0:
            continue
        px, pz = np.meshgrid(xs[j0:j1], zs[i0:i1])
        inside = points_in_polygon(px, pz, ring)
        window = hm.heights[i0:i1, j0:j1]
        np.maximum(window, np.where(inside, np.float32(height), np.float32(0)), out=window)
    return hm


def geometry_heightmap(city: City, cell: float = 0.5, source: str = "auto",
                       ctx: moderngl.Context | None = None) -> Heightmap:
    """The city's geometry heightmap: footprints rasterised on the CPU ("cpu"), or the mesh drawn top-down
    ("gpu"); "auto" takes the CPU for footprint cities and the GPU for loaded meshes."""
    if source == "auto":
        source = "cpu" if city.footprints and not city.loaded_mesh else "gpu"
    if source not in ("cpu", "gpu"):
        raise InvalidValueError(f"heightmap must be 'auto', 'cpu' or 'gpu', got {source!r}")
    return rasterise_footprints(city, cell) if source == "cpu" else render_heightmap(city, cell, ctx)


def points_in_polygon(px: np.ndarray, pz: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """Even-odd test of points (any shape) against a ring (k, 2)."""
    inside = np.zeros(px.shape, bool)
    k = len(ring)
    for a in range(k):
        (xa, za), (xb, zb) = ring[a], ring[(a + 1) % k]
        crosses = (za > pz) != (zb > pz)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_at = xa + (pz - za) * (xb - xa) / (zb - za)
        inside ^= crosses & (px < x_at)
    return inside


TOP_DOWN_VERTEX = """
#version 330
uniform mat4 projection;
in vec3 in_position;
void main() { gl_Position = projection * vec4(in_position, 1.0); }
"""
TOP_DOWN_FRAGMENT = """
#version 330
out vec4 colour;
void main() { colour = vec4(1.0); }
"""


def render_heightmap(city: City, cell: float = 0.5, ctx: moderngl.Context | None = None) -> Heightmap:
    """GPU heightmap: the city mesh drawn top-down, heights read from the depth buffer."""
    nz, nx = grid_for(city, cell)
    mesh = city.mesh()
    vertices = np.asarray(mesh.vertices, np.float64)
    y_lo = min(0.0, float(vertices[:, 1].min()))
    x0, z0 = float(city.bounds[0]), float(city.bounds[1])
    heights = render_top_down(vertices, np.asarray(mesh.faces), x0, z0, cell, (nz, nx),
                              (y_lo, float(vertices[:, 1].max()) + 1.0), ctx)
    return Heightmap(heights.astype(np.float32), x0, z0, cell)


def render_top_down(vertices: np.ndarray, faces: np.ndarray, x0: float, z0: float, cell: float,
                    shape: tuple[int, int], y_range: tuple[float, float],
                    ctx: moderngl.Context | None = None) -> np.ndarray:
    """Highest surface (nz, nx) float64 of triangles drawn top-down (orthographic, depth test) over a grid.

    Cell (i, j) reads the height at its centre; where nothing was drawn
    inside ``y_range`` (y_lo, y_hi) it reads y_lo (geometry outside the
    range is clipped).
    """
    nz, nx = shape
    if max(nz, nx) > MAX_TEXTURE:
        raise InvalidValueError(f"a {nx} x {nz} heightmap exceeds {MAX_TEXTURE} cells a side; use a larger cell")
    ctx = ctx or headless_context()
    y_lo, y_hi = y_range
    width, depth = nx * cell, nz * cell
    # x -> ndc x, z -> ndc y (row 0 = z0), higher y -> smaller depth so the top surface wins
    projection = np.array([
        [2 / width, 0, 0, -1 - 2 * x0 / width],
        [0, 0, 2 / depth, -1 - 2 * z0 / depth],
        [0, -2 / (y_hi - y_lo), 0, 1 + 2 * y_lo / (y_hi - y_lo)],
        [0, 0, 0, 1],
    ])
    program = ctx.program(vertex_shader=TOP_DOWN_VERTEX, fragment_shader=TOP_DOWN_FRAGMENT)
    vbo = ctx.buffer(np.asarray(vertices, np.float32).tobytes())
    ibo = ctx.buffer(np.asarray(faces, np.uint32).tobytes())
    vao = ctx.vertex_array(program, [(vbo, "3f", "in_position")], index_buffer=ibo)
    fbo = ctx.framebuffer(color_attachments=[ctx.renderbuffer((nx, nz), 4)],
                          depth_attachment=ctx.depth_texture((nx, nz)))
    try:
        fbo.use()
        ctx.viewport = (0, 0, nx, nz)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.CULL_FACE)
        fbo.clear(0, 0, 0, 0, depth=1.0)
        program["projection"].write(gl_bytes(projection))
        vao.render(moderngl.TRIANGLES)
        window_depth = read_depth(fbo).astype(np.float64)
    finally:
        for obj in (fbo, vao, ibo, vbo, program):
            obj.release()
    return y_lo + (1.0 - window_depth) * (y_hi - y_lo)  # depth 0..1 maps to y_hi..y_lo


@nb.njit(cache=True)
def _label_step_regions(heights, max_step, labels):
    """4-connected regions of cells joined by steps <= max_step; returns the region count."""
    nz, nx = heights.shape
    stack = np.empty(nz * nx, np.int64)
    count = 0
    for start in range(nz * nx):
        if labels.flat[start] >= 0:
            continue
        labels.flat[start] = count
        top = 0
        stack[0] = start
        while top >= 0:
            c = stack[top]
            top -= 1
            i, j = c // nx, c % nx
            h = heights[i, j]
            for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                a, b = i + di, j + dj
                if 0 <= a < nz and 0 <= b < nx and labels[a, b] < 0 and abs(heights[a, b] - h) <= max_step:
                    labels[a, b] = count
                    top += 1
                    stack[top] = a * nx + b
        count += 1
    return count


def walkable_mask(hm: Heightmap, max_step: float) -> np.ndarray:
    """Bool (nz, nx): cells of the largest region joined by steps of at most ``max_step``."""
    if not (math.isfinite(max_step) and max_step >= 0):
        raise InvalidValueError(f"max_step must be finite and >= 0, got {max_step}")
    labels = np.full(hm.shape, -1, np.int64)
    count = _label_step_regions(hm.heights, np.float32(max_step), labels)
    sizes = np.bincount(labels.ravel(), minlength=count)
    return labels == int(np.argmax(sizes))


@nb.njit(cache=True, inline="always")
def height_at(heights, x0, z0, inv_cell, x, z):
    """Height of the cell holding (x, z); +inf outside the map and for NaN (numba, scalar)."""
    fj = (x - x0) * inv_cell
    fi = (z - z0) * inv_cell
    if not (fi >= 0.0 and fj >= 0.0 and fi < heights.shape[0] and fj < heights.shape[1]):
        return np.inf  # compared as floats: int() of inf or of 1e19 would overflow
    return heights[int(fi), int(fj)]


@nb.njit(cache=True, inline="always")
def clamped_index(v, n):
    """``int(v)`` clamped to 0..n-1; NaN gives 0 (numba, scalar). Never int() of NaN, inf or 1e19."""
    if not v >= 1.0:  # also NaN and -inf
        return 0
    if v >= n - 1.0:
        return n - 1
    return int(v)


class LevelMap(NamedTuple):
    """A map read at an agent's height (:func:`level_bilinear`) as the kernels take it (read-only; the rule of
    :class:`engine.city.walls.WallGrid`): ``values`` and the surface ``heights`` (nz, nx) float32 on cells of
    ``cell`` m from (x0, z0)."""

    values: np.ndarray
    heights: np.ndarray
    x0: float
    z0: float
    cell: float


@nb.njit(cache=True, inline="always")
def level_bilinear(values, heights, x0, z0, cell, x, y, z, tolerance, outside):
    """``values`` (nz, nx) at the point (x, z) for something standing at height y (numba, scalar, float64).

    Bilinear between the four cell centres around the point, counting only
    the cells whose surface (``heights``) is within ``tolerance`` m of y (a
    point on a roof edge reads the roof, not the street below; the weights
    are renormalised); with none at its height, the nearest cell; off the
    map or NaN, ``outside``.
    """
    nz, nx = values.shape
    fx, fz = (x - x0) / cell, (z - z0) / cell
    if not (fx >= 0.0 and fz >= 0.0 and fx < nx and fz < nz):  # off the map, or NaN
        return outside
    gx, gz = fx - 0.5, fz - 0.5
    j0, i0 = int(math.floor(gx)), int(math.floor(gz))
    tx, tz = gx - j0, gz - i0
    total, weight = 0.0, 0.0
    for di in range(2):
        for dj in range(2):
            i, j = i0 + di, j0 + dj
            if i < 0 or j < 0 or i >= nz or j >= nx or abs(heights[i, j] - y) > tolerance:
                continue
            w = (tz if di else 1.0 - tz) * (tx if dj else 1.0 - tx)
            total += w * values[i, j]
            weight += w
    if weight > 1e-9:
        return total / weight
    return np.float64(values[clamped_index(fz, nz), clamped_index(fx, nx)])


@nb.njit(cache=True)
def _nearest_walkable(walkable, out):
    """Multi-source BFS: index (flat) of a nearest walkable cell for every cell (4-connected steps)."""
    nz, nx = walkable.shape
    queue = np.empty(nz * nx, np.int64)
    head, tail = 0, 0
    for c in range(nz * nx):
        if walkable.flat[c]:
            out.flat[c] = c
            queue[tail] = c
            tail += 1
        else:
            out.flat[c] = -1
    while head < tail:
        c = queue[head]
        head += 1
        i, j = c // nx, c % nx
        for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            a, b = i + di, j + dj
            if 0 <= a < nz and 0 <= b < nx and out[a, b] < 0:
                out[a, b] = out.flat[c]
                queue[tail] = a * nx + b
                tail += 1


def nearest_walkable(hm: Heightmap, walkable: np.ndarray, x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Points (n, 2) xz moved to the centre of a nearest walkable cell when theirs is not walkable.

    Points outside the map are first clamped onto its edge cells.
    """
    if not walkable.any():
        raise InvalidValueError("the map has no walkable cell")
    index = np.empty(hm.shape, np.int64)
    _nearest_walkable(walkable, index)
    nz, nx = hm.shape
    i, j = hm.cell_of(x, z)
    i, j = np.clip(i, 0, nz - 1), np.clip(j, 0, nx - 1)
    out = np.stack([np.asarray(x, np.float64), np.asarray(z, np.float64)], axis=1)
    inside_map = (out[:, 0] >= hm.x0) & (out[:, 0] < hm.x0 + nx * hm.cell) & \
                 (out[:, 1] >= hm.z0) & (out[:, 1] < hm.z0 + nz * hm.cell)
    bad = ~walkable[i, j] | ~inside_map
    target = index[i[bad], j[bad]]
    out[bad, 0] = hm.x0 + (target % nx + 0.5) * hm.cell
    out[bad, 1] = hm.z0 + (target // nx + 0.5) * hm.cell
    return out


def clearance(hm: Heightmap, below: float = 0.4) -> np.ndarray:
    """Metres (nz, nx) float64 from each cell centre to the nearest cell higher than ``below`` (the distance
    between centres less half a cell, so a lower bound to that cell's edge; 0 on such cells).

    Cells off the map count as open. Camera paths and probes use it to keep
    an eye out of walls (scipy's exact Euclidean distance transform).
    """
    heights = np.where(np.isfinite(hm.heights), hm.heights, np.inf)
    open_cells = heights <= below
    if open_cells.all():
        return np.full(hm.shape, np.inf)
    return np.maximum(distance_transform_edt(open_cells) - 0.5, 0.0) * hm.cell
