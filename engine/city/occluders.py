"""Occluders of the crowd: a kd-tree over the city's tiles (the thesis' 2.5D visibility structure).

The city is cut into square tiles of ``tile`` metres (4 x 4 cells of the
0.5 m navigation grid by default). Each tile gets, from the exact geometry:

- ``solid``: the height up to which the whole tile is solid (0: not an
  occluder), and ``owner``, the one or two footprints that make it solid
  (-1 for none, and in mesh cities);
- ``top``: the highest geometry touching it.

For footprint cities a tile is solid when one footprint polygon covers the
whole tile (shapely, exact), at the tallest such footprint's height (in
float32, rounded down), or when it is touched by exactly two footprints
whose union covers it, at the lower height: the seam between two touching
buildings is solid too (occluder fusion at the tile level). An occluder
never reaches outside the real prisms. For mesh cities (no
footprints) the tiles come from the geometry heightmap eroded by one cell
(3 x 3 minimum), so every occluder tile lies inside columns that reach at
least its height; a column with an overhang or an arch under its top is
taken as solid (a stated limit: the heightmap keeps only the top).

The kd-tree splits on tile edges, preferring the edge where most tiles
change their occluder (a wall), so leaves follow buildings; a leaf is
uniform (one occluder, or none), and empty leaves are at most ``max_leaf``
tiles a side so the front-to-back order stays fine. Nodes are stored
parents before children; each node keeps its tile range and the highest
geometry beneath it, each tile the index of its leaf.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numba as nb
import numpy as np
import shapely

from engine.city.heightmap import Heightmap
from engine.city.model import City
from engine.errors import InvalidValueError

TILE = 2.0          # m: tile side (4 navigation cells of 0.5 m)
MAX_LEAF = 8        # tiles: empty leaves are at most this many tiles a side
MIN_OCCLUDER = 0.5  # m: solid tiles lower than this (kerbs, steps) are not occluders


class TreeArrays(NamedTuple):
    """An :class:`OccluderTree`'s nodes as the culling kernels take them (read-only; the rule of
    :class:`engine.city.walls.WallGrid`): box, child, height, owner, top as in the tree, tiles of ``tile`` m from
    (x0, z0)."""

    box: np.ndarray
    child: np.ndarray
    height: np.ndarray
    owner: np.ndarray
    top: np.ndarray
    x0: float
    z0: float
    tile: float


@dataclass
class OccluderTree:
    """The kd-tree (see the module docstring); arrays indexed by node unless stated.

    tiles : (nz, nx) int32, each tile's leaf; x0, z0 : corner of tile (0, 0), m;
    box : (m, 4) int32 tile range i0, i1, j0, j1 (rows along z, columns along x, half open);
    child : (m, 2) int32, children (-1, -1 for a leaf); height : (m,) float32, a leaf's occluder height (0: none);
    owner : (m, 2) int32, the footprints a solid leaf lies in (-1: none, or a mesh city); top : (m,) float32, the
    highest geometry beneath the node.
    """

    tiles: np.ndarray
    x0: float
    z0: float
    tile: float
    box: np.ndarray
    child: np.ndarray
    height: np.ndarray
    owner: np.ndarray
    top: np.ndarray
    footprints: list[np.ndarray]
    footprint_heights: np.ndarray
    _index: shapely.STRtree | None = field(default=None, repr=False)

    @property
    def nodes(self) -> int:
        return len(self.box)

    @property
    def arrays(self) -> TreeArrays:
        """The nodes as the culling kernels take them."""
        return TreeArrays(self.box, self.child, self.height, self.owner, self.top, float(self.x0), float(self.z0),
                          float(self.tile))

    def leaf_rects(self) -> np.ndarray:
        """(m, 4) float64 x0, z0, x1, z1 of every node, m."""
        b = self.box.astype(np.float64)
        return np.stack([self.x0 + b[:, 2] * self.tile, self.z0 + b[:, 0] * self.tile,
                         self.x0 + b[:, 3] * self.tile, self.z0 + b[:, 1] * self.tile], axis=1)

    def occluders(self) -> np.ndarray:
        """Indices of the solid leaves."""
        return np.flatnonzero((self.child[:, 0] < 0) & (self.height > 0))

    def owners_holding(self, eye: np.ndarray) -> list[int]:
        """The footprints whose prisms hold the point ``eye`` (x, y, z) (their boundary included)."""
        if not self.footprints:
            return []
        if self._index is None:
            self._polygons = [_polygon(ring) for ring in self.footprints]
            self._index = shapely.STRtree(self._polygons)
        point = shapely.Point(float(eye[0]), float(eye[2]))
        return [int(f) for f in self._index.query(point, predicate="intersects")
                if eye[1] <= self.footprint_heights[f]]


def _polygon(ring: np.ndarray) -> shapely.Polygon:
    """The footprint's polygon (a self-touching ring: its area, never more)."""
    poly = shapely.Polygon(ring)
    return poly if poly.is_valid else poly.buffer(0)


def tile_classes(city: City, heightmap: Heightmap | None, tile: float) -> tuple[np.ndarray, ...]:
    """Per tile (nz, nx): solid height float32, owners (nz, nx, 2) int32, top float32 (see the module docstring)."""
    if not (math.isfinite(tile) and tile > 0):
        raise InvalidValueError(f"occluder tile must be > 0 m, got {tile}")
    x0, z0, x1, z1 = (float(b) for b in city.bounds)
    nx, nz = max(1, math.ceil((x1 - x0) / tile - 1e-9)), max(1, math.ceil((z1 - z0) / tile - 1e-9))
    solid, owner = np.zeros((nz, nx), np.float32), np.full((nz, nx, 2), -1, np.int32)
    top = np.zeros((nz, nx), np.float32)
    touching = np.zeros((nz, nx), np.int32)
    first = np.full((nz, nx, 2), -1, np.int32)  # the first two footprints touching each tile
    if city.footprints:
        polygons = [_polygon(ring) for ring in city.footprints]
        for f, (ring, h) in enumerate(zip(city.footprints, city.heights)):
            poly = polygons[f]
            lo, hi = ring.min(axis=0), ring.max(axis=0)
            j0, j1 = max(0, int((lo[0] - x0) // tile)), min(nx, int((hi[0] - x0) // tile) + 1)
            i0, i1 = max(0, int((lo[1] - z0) // tile)), min(nz, int((hi[1] - z0) // tile) + 1)
            if j1 <= j0 or i1 <= i0:
                continue
            jj, ii = np.meshgrid(np.arange(j0, j1), np.arange(i0, i1))
            boxes = shapely.box(x0 + jj * tile, z0 + ii * tile, x0 + (jj + 1) * tile, z0 + (ii + 1) * tile)
            shapely.prepare(poly)
            touch = shapely.intersects(poly, boxes)
            cover = touch & shapely.covers(poly, boxes)
            window = top[i0:i1, j0:j1]
            window[touch] = np.maximum(window[touch], h)
            low = _float32_down(h)
            taller = cover & (low > solid[i0:i1, j0:j1])
            solid[i0:i1, j0:j1][taller] = low
            owner[i0:i1, j0:j1, 0][taller] = f
            owner[i0:i1, j0:j1, 1][taller] = -1
            count = touching[i0:i1, j0:j1]
            slot = first[i0:i1, j0:j1]
            slot[touch & (count == 0), 0] = f
            slot[touch & (count == 1), 1] = f
            count[touch] += 1
        seams = np.argwhere((solid == 0) & (touching == 2))
        for i, j in seams:
            a, b = first[i, j]
            box = shapely.box(x0 + j * tile, z0 + i * tile, x0 + (j + 1) * tile, z0 + (i + 1) * tile)
            if shapely.union(polygons[a], polygons[b]).covers(box):
                solid[i, j], owner[i, j] = _float32_down(min(city.heights[a], city.heights[b])), (a, b)
    elif heightmap is not None:
        heights = np.where(np.isfinite(heightmap.heights), heightmap.heights, 0.0).astype(np.float32)
        eroded = _erode(heights)
        per = max(1, int(round(tile / heightmap.cell)))
        if abs(per * heightmap.cell - tile) > 1e-6:
            raise InvalidValueError(f"occluder tile {tile} m is not a whole number of {heightmap.cell} m cells")
        solid_full, top_full = _tile_reduce(eroded, heights, per, nz, nx,
                                            int(round((x0 - heightmap.x0) / heightmap.cell)),
                                            int(round((z0 - heightmap.z0) / heightmap.cell)))
        solid, top = solid_full, top_full
    solid[solid < MIN_OCCLUDER] = 0.0
    owner[solid == 0] = -1
    return solid, owner, top


def _float32_down(h: float) -> np.float32:
    """``h`` in float32, rounded down: an occluder never stands above its prism."""
    low = np.float32(h)
    return np.nextafter(low, np.float32(-np.inf)) if low > h else low


def _erode(h: np.ndarray) -> np.ndarray:
    """3 x 3 minimum (cells off the map count as ground)."""
    padded = np.pad(h, 1, constant_values=0.0)
    out = h.copy()
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            np.minimum(out, padded[1 + di: 1 + di + h.shape[0], 1 + dj: 1 + dj + h.shape[1]], out=out)
    return out


def _tile_reduce(eroded, heights, per, nz, nx, j_off, i_off):
    """Minimum of the eroded heights (solid; 0 for a tile not wholly on the map) and maximum of the heights
    within one cell around the tile (top) over each tile's ``per`` x ``per`` cells."""
    def blocks(values, pad_value, grow):
        # the map placed on the tiles' grid (cells off the map: pad_value), then cut into tile blocks
        grid = np.full((nz * per + 2 * grow, nx * per + 2 * grow), pad_value, np.float32)
        src = values[max(i_off - grow, 0):, max(j_off - grow, 0):]
        di, dj = max(grow - i_off, 0), max(grow - j_off, 0)
        h, w = min(src.shape[0], grid.shape[0] - di), min(src.shape[1], grid.shape[1] - dj)
        grid[di: di + h, dj: dj + w] = src[:h, :w]
        return grid
    solid = blocks(eroded, -np.inf, 0).reshape(nz, per, nx, per).min(axis=(1, 3))
    padded = blocks(heights, 0.0, 1)
    top = np.zeros((nz, nx), np.float32)
    for di in range(3):  # the cells of a tile and the ring around it: a 3 x 3 max of the per-tile maxima shifted
        for dj in range(3):
            window = padded[di: di + nz * per, dj: dj + nx * per]
            np.maximum(top, window.reshape(nz, per, nx, per).max(axis=(1, 3)), out=top)
    return np.maximum(solid, 0.0).astype(np.float32), top


def build_occluder_tree(city: City, heightmap: Heightmap | None = None, tile: float = TILE,
                        max_leaf: int = MAX_LEAF) -> OccluderTree:
    """The kd-tree of ``city`` (footprints, else ``heightmap`` for a mesh city); see the module docstring."""
    if max_leaf < 1:
        raise InvalidValueError(f"max_leaf must be >= 1 tile, got {max_leaf}")
    solid, owner, top = tile_classes(city, heightmap, tile)
    nz, nx = solid.shape
    box = np.zeros((2 * nz * nx, 4), np.int32)
    child = np.full((2 * nz * nx, 2), -1, np.int32)
    height, node_owner = np.zeros(2 * nz * nx, np.float32), np.full((2 * nz * nx, 2), -1, np.int32)
    node_top = np.zeros(2 * nz * nx, np.float32)
    tiles = np.zeros((nz, nx), np.int32)
    m = _build(solid, owner, top, max_leaf, box, child, height, node_owner, node_top, tiles)
    return OccluderTree(tiles, float(city.bounds[0]), float(city.bounds[1]), float(tile), box[:m].copy(),
                        child[:m].copy(), height[:m].copy(), node_owner[:m].copy(), node_top[:m].copy(),
                        list(city.footprints), np.asarray(city.heights, np.float64))


@nb.njit(cache=True)
def _key_differs(solid, owner, a0, b0, a1, b1):
    return (owner[a0, b0, 0] != owner[a1, b1, 0] or owner[a0, b0, 1] != owner[a1, b1, 1]
            or solid[a0, b0] != solid[a1, b1])


@nb.njit(cache=True)
def _best_edge(solid, owner, i0, i1, j0, j1, along_x):
    """The tile edge inside the range where most tile pairs change occluder (ties: nearest the middle);
    returns (edge, count), edge -1 when none changes."""
    best, best_count, best_off = -1, 0, 1 << 30
    if along_x:
        mid2 = j0 + j1
        for e in range(j0 + 1, j1):
            count = 0
            for i in range(i0, i1):
                if _key_differs(solid, owner, i, e - 1, i, e):
                    count += 1
            off = abs(2 * e - mid2)
            if count > best_count or (count == best_count and count > 0 and off < best_off):
                best, best_count, best_off = e, count, off
    else:
        mid2 = i0 + i1
        for e in range(i0 + 1, i1):
            count = 0
            for j in range(j0, j1):
                if _key_differs(solid, owner, e - 1, j, e, j):
                    count += 1
            off = abs(2 * e - mid2)
            if count > best_count or (count == best_count and count > 0 and off < best_off):
                best, best_count, best_off = e, count, off
    return best, best_count


@nb.njit(cache=True)
def _build(solid, owner, top, max_leaf, box, child, height, node_owner, node_top, tiles):
    """Fill the node arrays (parents first) and ``tiles``; returns the node count."""
    nz, nx = solid.shape
    box[0, 0], box[0, 1], box[0, 2], box[0, 3] = 0, nz, 0, nx
    count = 1
    stack = np.empty(2 * nz * nx + 1, np.int64)
    stack[0] = 0
    sp = 1
    while sp > 0:
        sp -= 1
        node = stack[sp]
        i0, i1, j0, j1 = box[node, 0], box[node, 1], box[node, 2], box[node, 3]
        t = np.float32(0.0)
        for i in range(i0, i1):
            for j in range(j0, j1):
                t = max(t, top[i, j])
        node_top[node] = t
        wide = j1 - j0 >= i1 - i0
        edge, changes = _best_edge(solid, owner, i0, i1, j0, j1, wide)
        along_x = wide
        if changes == 0:
            edge, changes = _best_edge(solid, owner, i0, i1, j0, j1, not wide)
            along_x = not wide
        if changes == 0:  # uniform: a leaf, unless an empty one is too large
            if solid[i0, j0] == 0 and max(i1 - i0, j1 - j0) > max_leaf:
                along_x = wide
                edge = (j0 + j1) // 2 if wide else (i0 + i1) // 2
            else:
                height[node] = solid[i0, j0]
                node_owner[node, 0], node_owner[node, 1] = owner[i0, j0, 0], owner[i0, j0, 1]
                for i in range(i0, i1):
                    for j in range(j0, j1):
                        tiles[i, j] = node
                continue
        a, b = count, count + 1
        count += 2
        child[node, 0], child[node, 1] = a, b
        for c in (a, b):
            box[c, 0], box[c, 1], box[c, 2], box[c, 3] = i0, i1, j0, j1
        if along_x:
            box[a, 3], box[b, 2] = edge, edge
        else:
            box[a, 1], box[b, 0] = edge, edge
        stack[sp], stack[sp + 1] = b, a
        sp += 2
    return count
