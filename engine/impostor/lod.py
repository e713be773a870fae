"""Pre-filtered lower-resolution copies of every sample (texture LOD), built from the level-0 pages.

Far agents are a few pixels tall: sampling their full-resolution images
with nearest filtering aliases and touches more texture than it shows.
Level k holds every stored sample's crop halved k times, each crop
filtered on its own and packed into its own pages with a 1-pixel gutter (slots aligned to 4-pixel blocks),
so no level ever mixes two samples. A mirrored record (``--mirror``) gets
its own level pixels, its partner's crop flipped and then halved: halving
first and flipping after would shift odd widths by a texel.

A level's texels keep how much of them is covered, so an antialiased
impostor (the crowd shader's ``covered_colour``) reads the same coverage
at every level. Level texels (RGBA8 each page):

- albedo: the mean colour of the block's majority region, and that
  region's id + 1 (region ids are never averaged; 0: nothing covered);
  the majority is by covered area, among the covered texels only;
- normal: the region's mean normal in octahedral coordinates
  (``light_code.octahedral_uv``, u and v as unorm8), the covered fraction
  of the level-0 texels beneath (unorm8), the region's mean depth.

Level 0 (the bake's own format: normal xyz, depth) is converted first
(:func:`as_level_texels`: coverage 1 where covered). The selection picks
each impostor's level from its size on screen (``ImpostorSelect``); the
crowd shader samples that level's pages. Memory: each level about a
quarter of the one before.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from engine.impostor.database import ImpostorDatabase
from engine.impostor.packing import BLOCK, pack_shelves
from engine.render.light_code import octahedral_uv, unit_from_octahedral_uv

LEVELS = 3  # levels above 0: texel ratios up to 8 are filtered, beyond that level 3 is used


@dataclass
class LodLevel:
    """One level: pages, and per record (N,) its page (-1: nothing) and uv rectangle (N, 4) in its page."""

    albedo_pages: list[np.ndarray]
    normal_pages: list[np.ndarray]
    page: np.ndarray
    uv: np.ndarray

    @property
    def nbytes(self) -> int:
        return int(sum(p.nbytes for p in self.albedo_pages) + sum(p.nbytes for p in self.normal_pages))


@nb.njit(cache=True, inline="always")
def _unorm8(x):
    return np.uint8(min(255.0, max(0.0, x * 255.0 + 0.5)))


@nb.njit(cache=True)
def as_level_texels(albedo, normal, out_albedo, out_normal):
    """A level-0 crop (h, w, 4) uint8 pair in the levels' format (module doc): coverage 1 where covered."""
    for i in range(albedo.shape[0]):
        for j in range(albedo.shape[1]):
            if albedo[i, j, 3] == 0:
                out_albedo[i, j, :] = 0
                out_normal[i, j, :] = 0
                continue
            out_albedo[i, j, :] = albedo[i, j, :]
            u, v = octahedral_uv(normal[i, j, 0] / 127.5 - 1.0, normal[i, j, 1] / 127.5 - 1.0,
                                 normal[i, j, 2] / 127.5 - 1.0)
            out_normal[i, j, 0] = _unorm8(0.5 * u + 0.5)
            out_normal[i, j, 1] = _unorm8(0.5 * v + 0.5)
            out_normal[i, j, 2] = 255
            out_normal[i, j, 3] = normal[i, j, 3]


@nb.njit(cache=True)
def downsample(albedo, normal, out_albedo, out_normal):
    """Halve one crop in the levels' format: (h, w, 4) uint8 pair -> ((h + 1) // 2, (w + 1) // 2, 4) (module doc;
    texels past an odd edge count as empty)."""
    h, w = albedo.shape[0], albedo.shape[1]
    ids, ys, xs = np.zeros(4, np.int64), np.zeros(4, np.int64), np.zeros(4, np.int64)  # scratch, once a crop
    cover, sums = np.zeros(4), np.zeros(7)
    for i in range(out_albedo.shape[0]):
        for j in range(out_albedo.shape[1]):
            count, total = 0, 0.0
            for di in range(2):
                for dj in range(2):
                    y, x = 2 * i + di, 2 * j + dj
                    if y < h and x < w and albedo[y, x, 3] != 0:
                        ids[count], cover[count], ys[count], xs[count] = albedo[y, x, 3], normal[y, x, 2] / 255.0, y, x
                        total += cover[count]
                        count += 1
            if count == 0:
                out_albedo[i, j, :] = 0
                out_normal[i, j, :] = 0
                continue
            best, best_cover = 0, -1.0
            for a in range(count):  # the region covering most; ties to the first in scan order
                area = 0.0
                for b in range(count):
                    if ids[b] == ids[a]:
                        area += cover[b]
                if area > best_cover:
                    best, best_cover = ids[a], area
            sums[:] = 0.0
            weight = 0.0
            for a in range(count):
                if ids[a] != best:
                    continue
                c, y, x = max(cover[a], 1e-6), ys[a], xs[a]
                weight += c
                for k in range(3):
                    sums[k] += c * albedo[y, x, k]
                nx, ny, nz = unit_from_octahedral_uv(normal[y, x, 0] / 127.5 - 1.0, normal[y, x, 1] / 127.5 - 1.0)
                sums[3] += c * nx
                sums[4] += c * ny
                sums[5] += c * nz
                sums[6] += c * normal[y, x, 3]
            for k in range(3):
                out_albedo[i, j, k] = np.uint8(min(255.0, sums[k] / weight + 0.5))
            out_albedo[i, j, 3] = best
            u, v = octahedral_uv(sums[3], sums[4], sums[5])
            out_normal[i, j, 0] = _unorm8(0.5 * u + 0.5)
            out_normal[i, j, 1] = _unorm8(0.5 * v + 0.5)
            out_normal[i, j, 2] = _unorm8(total / 4.0)
            out_normal[i, j, 3] = np.uint8(min(255.0, sums[6] / weight + 0.5))


def level_texels(albedo: np.ndarray, normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A level-0 crop in the levels' format (see :func:`as_level_texels`)."""
    out_a, out_n = np.empty_like(albedo), np.empty_like(normal)
    as_level_texels(np.ascontiguousarray(albedo), np.ascontiguousarray(normal), out_a, out_n)
    return out_a, out_n


def halve(albedo: np.ndarray, normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One crop in the levels' format halved (see :func:`downsample`)."""
    shape = ((albedo.shape[0] + 1) // 2, (albedo.shape[1] + 1) // 2, 4)
    out_a, out_n = np.empty(shape, np.uint8), np.empty(shape, np.uint8)
    downsample(np.ascontiguousarray(albedo), np.ascontiguousarray(normal), out_a, out_n)
    return out_a, out_n


def build_levels(db: ImpostorDatabase, levels: int = LEVELS) -> list[LodLevel]:
    """Levels 1..``levels`` of ``db`` (cached on the database object)."""
    cached = getattr(db, "_lod_levels", None)
    if cached is not None and len(cached) >= levels:
        return cached[:levels]
    stored = np.flatnonzero(db.page >= 0)  # every record that shows something owns its level pixels
    crops = []
    for r in stored:
        x, y, w, h = (int(v) for v in db.rect[r])
        p = int(db.page[r])
        albedo, normal = db.albedo_pages[p][y:y + h, x:x + w], db.normal_pages[p][y:y + h, x:x + w]
        if db.mirrored[r]:  # its partner's pixels flipped before halving: flipping after would shift odd widths
            albedo, normal = albedo[:, ::-1], normal[:, ::-1]  # by a texel (normal x: flipped by the shader)
        crops.append(level_texels(albedo, normal))
    page_size = int(db.params.get("page_size", 4096))
    out = []
    for _ in range(levels):
        crops = [halve(a, n) for a, n in crops]
        sizes = np.array([[a.shape[1], a.shape[0]] for a, _ in crops], np.int64).reshape(-1, 2)
        order = np.argsort(-sizes[:, 1], kind="stable")
        packing = pack_shelves(sizes[order], page_size, gutter=1, align=BLOCK)
        albedo_pages = [np.zeros((hh, packing.width, 4), np.uint8) for hh in packing.heights]
        normal_pages = [np.zeros((hh, packing.width, 4), np.uint8) for hh in packing.heights]
        page = np.full(db.count, -1, np.int16)
        uv = np.zeros((db.count, 4), np.float32)
        for slot, i in enumerate(order):
            a, n = crops[i]
            p, x, y = int(packing.page[slot]), int(packing.x[slot]), int(packing.y[slot])
            h, w = a.shape[:2]
            albedo_pages[p][y:y + h, x:x + w] = a
            normal_pages[p][y:y + h, x:x + w] = n
            ph = albedo_pages[p].shape[0]
            record = int(stored[i])
            page[record] = p
            uv[record] = (x / packing.width, y / ph, (x + w) / packing.width, (y + h) / ph)
        out.append(LodLevel(albedo_pages, normal_pages, page, uv))
    db._lod_levels = out
    return out
