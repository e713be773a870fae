"""Walls: the exact edges agents may not cross, and a grid to find the ones near a point.

Navigation's own walkable representation, kept apart from the geometry
heightmap (which lighting, shadows and culling read): a wall is a line
segment, taken

- from a footprint city: every edge of every footprint taller than
  ``max_step`` (steps and platforms up to ``max_step`` are climbed), exact
  whatever the polygon's shape or thickness (a 10 cm garden wall stays a
  wall; a 0.7 m opening stays 0.7 m wide);
- from a mesh city (no footprints): the boundary between walkable and
  non-walkable heightmap cells, merged into runs (the heightmap is that
  city's only geometry);
- and always the four edges of the map.

:class:`Walls` buckets the segments in a grid: cell c lists every segment
within ``reach`` of any point of c (``reach`` = largest radius plus longest
step the crowd is built for), so a swept disc of radius r and step length
l with r + l <= reach needs one cell's list, and an empty list (most of a
street) is the fast path. Longer reaches scan the surrounding rings of
cells; nothing is missed at any radius or step length.

A disc of radius r moving from p by d is *clear* (:func:`step_clear`) when
no segment comes closer to the path p..p+d than min(r, its distance from
p) (the distance along a straight path is convex, so the segment-segment
distance is the minimum over the path: no tunnelling at any speed or dt).
An agent already closer than r (rounding) may slide along or away, never
closer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numba as nb
import numpy as np

from engine.city.heightmap import Heightmap
from engine.city.model import City
from engine.errors import InvalidValueError


@nb.njit(cache=True, inline="always")
def point_segment_d2(px, pz, ax, az, bx, bz):
    """Squared distance from point p to segment ab (numba, scalar, float64)."""
    ux, uz = bx - ax, bz - az
    wx, wz = px - ax, pz - az
    length2 = ux * ux + uz * uz
    t = 0.0
    if length2 > 0.0:
        t = min(max((wx * ux + wz * uz) / length2, 0.0), 1.0)
    dx, dz = wx - t * ux, wz - t * uz
    return dx * dx + dz * dz


@nb.njit(cache=True, inline="always")
def _orient(ax, az, bx, bz, cx, cz):
    return (bx - ax) * (cz - az) - (bz - az) * (cx - ax)


@nb.njit(cache=True, inline="always")
def segments_d2(px, pz, qx, qz, ax, az, bx, bz):
    """Squared distance between segments pq and ab: 0 when they cross, else the least endpoint distance."""
    o1, o2 = _orient(px, pz, qx, qz, ax, az), _orient(px, pz, qx, qz, bx, bz)
    o3, o4 = _orient(ax, az, bx, bz, px, pz), _orient(ax, az, bx, bz, qx, qz)
    if ((o1 > 0.0 and o2 < 0.0) or (o1 < 0.0 and o2 > 0.0)) and ((o3 > 0.0 and o4 < 0.0) or (o3 < 0.0 and o4 > 0.0)):
        return 0.0
    return min(min(point_segment_d2(px, pz, ax, az, bx, bz), point_segment_d2(qx, qz, ax, az, bx, bz)),
               min(point_segment_d2(ax, az, px, pz, qx, qz), point_segment_d2(bx, bz, px, pz, qx, qz)))


class WallGrid(NamedTuple):
    """The wall grid as the kernels take it (:attr:`Walls.grid`): one argument, so no two of its numbers can
    be swapped. Cell c = i * nx + j (cells of 1 / ``inv`` m from (x0, z0)) lists the walls
    ``items[starts[c]:starts[c + 1]]``, rows of ``segments`` (m, 4) float64 ``ax az bx bz``; each cell lists
    every wall within ``reach`` m of it, and bit c % 8 of ``listed[c // 8]`` (uint8) is set when it lists any
    (:func:`lists_walls`).

    The kernels' rule for named tuples (``tests/test_named_tuples.py``):
    read the fields by attribute (``walls.starts``) before the parallel
    loop and hand them to the scalar helpers (:func:`step_clear`), as an
    array taken out of a tuple inside the loop costs numba a reference
    count, an atomic operation both threads contend for (the step
    resolution, written so, was measurably slower); and write only plain
    array arguments, as numba's parallel loops lose writes into a tuple's
    arrays."""

    starts: np.ndarray  # (nz * nx + 1,) int32
    items: np.ndarray  # int32
    segments: np.ndarray
    x0: float
    z0: float
    inv: float
    nz: int
    nx: int
    reach: float
    listed: np.ndarray  # (ceil(nz * nx / 8),) uint8


@nb.njit(cache=True, inline="always")
def lists_walls(listed, c):
    """Whether cell c of a :class:`WallGrid` lists any wall (its bit in the ``listed`` bitmap)."""
    return (listed[c >> 3] >> (c & 7)) & 1 != 0


@nb.njit(cache=True, inline="always")
def _scan(starts, items, segments, gx0, gz0, inv, nz, nx, reach, listed, x, z, dx, dz, radius, limit):
    """(squared distance to the nearest wall, capped at max(limit, reach)^2; whether the disc's sweep by
    (dx, dz) is refused), over the walls within reach of the sweep and of ``limit``. Off the grid: (0, True)."""
    fi, fj = (z - gz0) * inv, (x - gx0) * inv
    if not (fi >= 0.0 and fj >= 0.0 and fi < nz and fj < nx):
        return 0.0, True
    ci, cj = int(fi), int(fj)
    length = math.sqrt(dx * dx + dz * dz)
    extra = max(radius + length, limit) - reach
    rings = 0 if extra <= 0.0 else int(math.ceil(extra * inv)) + 1
    qx, qz = x + dx, z + dz
    r2 = radius * radius
    # a wall further than this from the start stays further than the radius from the whole sweep (the triangle
    # inequality, with a margin far above the rounding): its sweep test is left out, the answer the same
    near = (radius + length) * (1.0 + 1e-6) + 1e-9
    best = max(limit, reach) ** 2
    for i in range(max(ci - rings, 0), min(ci + rings + 1, nz)):
        for j in range(max(cj - rings, 0), min(cj + rings + 1, nx)):
            c = i * nx + j
            if not lists_walls(listed, c):  # most cells: the bitmap answers without the starts
                continue
            for k in range(starts[c], starts[c + 1]):
                s = items[k]
                ax, az, bx, bz = segments[s, 0], segments[s, 1], segments[s, 2], segments[s, 3]
                start = point_segment_d2(x, z, ax, az, bx, bz)
                best = min(best, start)
                if radius > 0.0 and start <= near * near:
                    swept = segments_d2(x, z, qx, qz, ax, az, bx, bz)
                    if swept < min(r2, start) * (1.0 - 1e-9):
                        return best, True
    return best, False


@nb.njit(cache=True, inline="always")
def step_clear(starts, items, segments, gx0, gz0, inv, nz, nx, reach, listed, x, z, dx, dz, radius):
    """Whether a disc of ``radius`` at (x, z) may move by (dx, dz) (module docstring; numba, scalar, float64),
    past the walls of a :class:`WallGrid` given field by field (``step_clear(*walls.grid, x, z, ...)``).

    A start off the grid (or NaN) is never clear.
    """
    return not _scan(starts, items, segments, gx0, gz0, inv, nz, nx, reach, listed, x, z, dx, dz, radius, 0.0)[1]


@nb.njit(cache=True, inline="always")
def surely_clear(listed, gx0, gz0, inv, nz, nx, reach, x, z, span, radius):
    """Whether every sweep from (x, z) no longer than ``span`` (m) of a disc of ``radius`` is clear
    (:func:`step_clear` is True for it) because the start's own cell lists no wall and such a sweep reads no
    other cell: radius + span within the grid's ``reach``, with a margin far above the rounding of a sweep's
    length. False says nothing (test the sweep); off the grid or NaN it is False. The common case of the
    passes that test every agent's step, answered from the bitmap without :func:`_scan`'s setting up."""
    if not radius + span * (1.0 + 1e-6) + 1e-9 <= reach:  # _scan then reads the start's own cell alone
        return False
    fi, fj = (z - gz0) * inv, (x - gx0) * inv  # as _scan finds that cell
    if not (fi >= 0.0 and fj >= 0.0 and fi < nz and fj < nx):
        return False
    return not lists_walls(listed, int(fi) * nx + int(fj))


@nb.njit(cache=True, inline="always")
def wall_distance(starts, items, segments, gx0, gz0, inv, nz, nx, reach, listed, x, z, limit):
    """Distance from (x, z) to the nearest wall (a :class:`WallGrid` field by field), exact up to max(``limit``,
    ``reach``) and capped there (numba, scalar; 0 off the grid). Within ``reach`` the point's own cell lists
    every wall; further limits scan the rings of cells around it."""
    return math.sqrt(_scan(starts, items, segments, gx0, gz0, inv, nz, nx, reach, listed, x, z, 0.0, 0.0, 0.0,
                           limit)[0])


@nb.njit(cache=True)
def _bucket(segments, gx0, gz0, cell, nz, nx, reach, starts, items, fill):
    """Two passes over the segments (count with ``items`` empty, then fill): cells within ``reach`` of each."""
    half = 0.5 * cell
    pad = reach + half * math.sqrt(2.0)  # a cell's points lie within half a diagonal of its centre
    for s in range(segments.shape[0]):
        ax, az, bx, bz = segments[s, 0], segments[s, 1], segments[s, 2], segments[s, 3]
        i0 = max(int(math.floor((min(az, bz) - reach - gz0) / cell)), 0)
        i1 = min(int(math.floor((max(az, bz) + reach - gz0) / cell)), nz - 1)
        j0 = max(int(math.floor((min(ax, bx) - reach - gx0) / cell)), 0)
        j1 = min(int(math.floor((max(ax, bx) + reach - gx0) / cell)), nx - 1)
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                cx, cz = gx0 + (j + 0.5) * cell, gz0 + (i + 0.5) * cell
                if point_segment_d2(cx, cz, ax, az, bx, bz) <= pad * pad:
                    c = i * nx + j
                    if items.shape[0] == 0:
                        starts[c + 1] += 1
                    else:
                        items[fill[c]] = s
                        fill[c] += 1


@nb.njit(cache=True, parallel=True)
def wall_clearance(walls, x, z, limit, out):
    """:func:`wall_distance` of points (n,) float64 into ``out`` (n,) float64 (``walls`` a :class:`WallGrid`)."""
    starts, items, segments = walls.starts, walls.items, walls.segments  # apart before the loop (WallGrid)
    gx0, gz0, inv, nz, nx, reach, listed = walls.x0, walls.z0, walls.inv, walls.nz, walls.nx, walls.reach, walls.listed
    for r in nb.prange(x.shape[0]):
        out[r] = wall_distance(starts, items, segments, gx0, gz0, inv, nz, nx, reach, listed, x[r], z[r], limit)


MOVES = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))  # bit k of a move mask


@nb.njit(cache=True, inline="always")
def move(k):
    """Offset (di, dj) of move k (rows, columns), as in :data:`MOVES`."""
    return (k // 3 - 1, k % 3 - 1) if k < 4 else ((k + 1) // 3 - 1, (k + 1) % 3 - 1)


@nb.njit(cache=True, parallel=True)
def crossing_moves(walls, x0, z0, cell, out):
    """Bit k of ``out[i, j]`` (nz, nx) uint8: the straight move between the centres of cell (i, j) and of its
    neighbour ``MOVES[k]`` (cells of ``cell`` m from (x0, z0)) crosses a wall (or touches one within 1 um);
    ``walls`` a :class:`WallGrid`."""
    starts, items, segments = walls.starts, walls.items, walls.segments
    gx0, gz0, inv, gnz, gnx, reach = walls.x0, walls.z0, walls.inv, walls.nz, walls.nx, walls.reach
    listed = walls.listed
    nz, nx = out.shape
    for i in nb.prange(nz):
        for j in range(nx):
            px, pz = x0 + (j + 0.5) * cell, z0 + (i + 0.5) * cell
            mask = 0
            for k in range(8):
                di, dj = move(k)
                blocked = _scan(starts, items, segments, gx0, gz0, inv, gnz, gnx, reach, listed, px, pz,
                                dj * cell, di * cell, 1e-6, 0.0)[1]
                if blocked:
                    mask |= 1 << k
            out[i, j] = mask


MAX_LISTED = np.iinfo(np.int32).max  # walls listed in the grid's cells, all told: its starts and items are int32


@dataclass
class Walls:
    """Wall segments (m, 4) float64 ``x0 z0 x1 z1`` (local) bucketed on a grid (module docstring): cell c's walls
    are ``items[starts[c]:starts[c + 1]]``, both int32 (a grid listing 2^31 walls or more is refused)."""

    segments: np.ndarray
    x0: float
    z0: float
    width: float
    depth: float
    cell: float = 1.0
    reach: float = 1.5
    starts: np.ndarray = field(init=False, repr=False)
    items: np.ndarray = field(init=False, repr=False)
    listed: np.ndarray = field(init=False, repr=False)  # the cells that list any wall, a bit each (WallGrid)

    def __post_init__(self) -> None:
        self.segments = np.ascontiguousarray(np.asarray(self.segments, np.float64).reshape(-1, 4))
        if not np.isfinite(self.segments).all():
            raise InvalidValueError("wall segments must be finite")
        for name in ("cell", "reach", "width", "depth"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise InvalidValueError(f"Walls.{name} must be > 0, got {value}")
        self.nz, self.nx = max(1, math.ceil(self.depth / self.cell)), max(1, math.ceil(self.width / self.cell))
        self.starts = np.zeros(self.nz * self.nx + 1, np.int64)
        none = np.zeros(0, np.int32)
        _bucket(self.segments, self.x0, self.z0, self.cell, self.nz, self.nx, self.reach, self.starts, none, none)
        np.cumsum(self.starts, out=self.starts)
        if self.starts[-1] > MAX_LISTED:
            raise InvalidValueError(f"the wall grid would list {int(self.starts[-1]):,} walls in its cells (at most "
                                    f"2^31 - 1): take a larger Walls.cell or a smaller reach")
        self.items = np.empty(int(self.starts[-1]), np.int32)
        _bucket(self.segments, self.x0, self.z0, self.cell, self.nz, self.nx, self.reach, self.starts, self.items,
                self.starts[:-1].copy())
        self.starts = self.starts.astype(np.int32)  # half the bytes for every lookup of a cell's walls
        self.listed = np.packbits(np.diff(self.starts) > 0, bitorder="little")  # bit c % 8 of byte c // 8

    @property
    def grid(self) -> WallGrid:
        """The walls as the kernels take them (:func:`step_clear`, :func:`wall_distance`)."""
        return WallGrid(self.starts, self.items, self.segments, float(self.x0), float(self.z0), 1.0 / self.cell,
                        self.nz, self.nx, float(self.reach), self.listed)

    def moves(self, x0: float, z0: float, cell: float, shape: tuple[int, int]) -> np.ndarray:
        """:func:`crossing_moves` masks (nz, nx) uint8 of a grid of ``cell`` m from (x0, z0)."""
        out = np.zeros(shape, np.uint8)
        crossing_moves(self.grid, float(x0), float(z0), float(cell), out)
        return out

    def distance(self, x: np.ndarray, z: np.ndarray, up_to: float = 0.0) -> np.ndarray:
        """Distance (n,) float64 of points to the nearest wall, exact up to max(``up_to``, ``reach``) and capped
        there (0 off the map)."""
        x, z = np.ascontiguousarray(x, np.float64).ravel(), np.ascontiguousarray(z, np.float64).ravel()
        out = np.empty(len(x))
        wall_clearance(self.grid, x, z, float(up_to), out)
        return out


def footprint_walls(city: City, max_step: float) -> np.ndarray:
    """Edges (m, 4) of every footprint taller than ``max_step``."""
    parts = [np.concatenate([ring, np.roll(ring, -1, axis=0)], axis=1)
             for ring, height in zip(city.footprints, city.heights) if height > max_step]
    return np.concatenate(parts) if parts else np.zeros((0, 4))


def heightmap_walls(hm: Heightmap, walkable: np.ndarray, max_step: float) -> np.ndarray:
    """Cell edges (m, 4) between a walkable cell and another cell, or a neighbour more than ``max_step``
    higher or lower, merged into straight runs."""
    padded = np.pad(walkable, 1, constant_values=False)
    heights = np.pad(np.where(np.isfinite(hm.heights), hm.heights, np.inf).astype(np.float64), 1,
                     constant_values=np.inf)
    segments = []
    for axis in (0, 1):
        # edges across rows (constant z) for axis 0, across columns (constant x) for axis 1
        with np.errstate(invalid="ignore"):
            ledge = np.abs(np.diff(heights, axis=axis)) > max_step
        both = padded[1:] & padded[:-1] if axis == 0 else padded[:, 1:] & padded[:, :-1]
        change = (np.diff(padded.astype(np.int8), axis=axis) != 0) | (both & ledge)
        change = change[:, 1:-1] if axis == 0 else change[1:-1, :]
        for line in range(change.shape[axis]):
            run = change[line] if axis == 0 else change[:, line]
            edges = np.flatnonzero(np.diff(np.concatenate([[0], run.astype(np.int8), [0]])))
            for a, b in zip(edges[::2], edges[1::2]):
                if axis == 0:
                    z = hm.z0 + line * hm.cell
                    segments.append((hm.x0 + a * hm.cell, z, hm.x0 + b * hm.cell, z))
                else:
                    x = hm.x0 + line * hm.cell
                    segments.append((x, hm.z0 + a * hm.cell, x, hm.z0 + b * hm.cell))
    return np.asarray(segments, np.float64).reshape(-1, 4)


def build_walls(city: City, hm: Heightmap, walkable: np.ndarray, max_step: float, reach: float,
                cell: float = 1.0) -> Walls:
    """The walls of a city: its footprints' edges (else the heightmap's), and the map's edges."""
    nz, nx = hm.shape
    width, depth = nx * hm.cell, nz * hm.cell
    x1, z1 = hm.x0 + width, hm.z0 + depth
    edges = np.array([(hm.x0, hm.z0, x1, hm.z0), (x1, hm.z0, x1, z1), (x1, z1, hm.x0, z1), (hm.x0, z1, hm.x0, hm.z0)])
    exact = city.footprints and not city.loaded_mesh
    inner = footprint_walls(city, max_step) if exact else heightmap_walls(hm, walkable, max_step)
    return Walls(np.concatenate([inner, edges]), hm.x0, hm.z0, width, depth, cell, reach)
