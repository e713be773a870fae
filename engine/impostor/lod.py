"""Pre-filtered lower-resolution copies of every sample (texture LOD), built from the level-0 pages.

Far agents are a few pixels tall: sampling their full-resolution images
with nearest filtering aliases (most of the orbit view's error) and touches
more texture than it shows. Level k holds every stored sample's crop
halved k times, each crop filtered on its own and packed into its own pages
with a 1-pixel gutter, so no level ever mixes two samples. A 2 x 2 block
becomes one texel of its majority region (region ids are never averaged;
an empty majority stays empty, ties going to the region), whose colour,
normal and depth are the means over the texels of that region.

The selection picks each impostor's level from its size on screen (about
one texel per pixel: ``ImpostorSelect``); the crowd shader samples that
level's pages. Memory: each level about a quarter of the one before.
"""

from __future__ import annotations

from dataclasses import dataclass

import math

import numba as nb
import numpy as np

from engine.impostor.database import ImpostorDatabase
from engine.impostor.packing import pack_shelves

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


@nb.njit(cache=True)
def downsample(albedo, normal, out_albedo, out_normal):
    """Halve one crop: (h, w, 4) uint8 pair -> ((h + 1) // 2, (w + 1) // 2, 4) by majority region (module doc)."""
    h, w = albedo.shape[0], albedo.shape[1]
    for i in range(out_albedo.shape[0]):
        for j in range(out_albedo.shape[1]):
            ids = np.zeros(4, np.int64)
            count = 0
            for di in range(2):
                for dj in range(2):
                    y, x = 2 * i + di, 2 * j + dj
                    if y < h and x < w:
                        ids[count] = albedo[y, x, 3]
                        count += 1
            best, best_n, empty = 0, 0, 0
            for a in range(count):
                if ids[a] == 0:
                    empty += 1
                    continue
                n = 0
                for b in range(count):
                    if ids[b] == ids[a]:
                        n += 1
                if n > best_n:
                    best, best_n = ids[a], n
            if best_n == 0 or empty > best_n:
                out_albedo[i, j, :] = 0
                out_normal[i, j, :] = 0
                continue
            sums = np.zeros(7)
            for di in range(2):
                for dj in range(2):
                    y, x = 2 * i + di, 2 * j + dj
                    if y < h and x < w and albedo[y, x, 3] == best:
                        for c in range(3):
                            sums[c] += albedo[y, x, c]
                        for c in range(3):
                            sums[3 + c] += normal[y, x, c] / 127.5 - 1.0
                        sums[6] += normal[y, x, 3]
            for c in range(3):
                out_albedo[i, j, c] = np.uint8(min(255.0, sums[c] / best_n + 0.5))
            out_albedo[i, j, 3] = best
            length = math.sqrt(sums[3] ** 2 + sums[4] ** 2 + sums[5] ** 2)
            for c in range(3):
                v = sums[3 + c] / length if length > 0 else 0.0
                out_normal[i, j, c] = np.uint8(min(255.0, max(0.0, (v + 1.0) * 127.5 + 0.5)))
            out_normal[i, j, 3] = np.uint8(min(255.0, sums[6] / best_n + 0.5))


def halve(albedo: np.ndarray, normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One crop halved (see :func:`downsample`)."""
    shape = ((albedo.shape[0] + 1) // 2, (albedo.shape[1] + 1) // 2, 4)
    out_a, out_n = np.empty(shape, np.uint8), np.empty(shape, np.uint8)
    downsample(np.ascontiguousarray(albedo), np.ascontiguousarray(normal), out_a, out_n)
    return out_a, out_n


def build_levels(db: ImpostorDatabase, levels: int = LEVELS) -> list[LodLevel]:
    """Levels 1..``levels`` of ``db`` (cached on the database object)."""
    cached = getattr(db, "_lod_levels", None)
    if cached is not None and len(cached) >= levels:
        return cached[:levels]
    stored = np.flatnonzero((db.page >= 0) & ~db.mirrored)  # records that own their pixels
    crops = []
    for r in stored:
        x, y, w, h = (int(v) for v in db.rect[r])
        p = int(db.page[r])
        crops.append((db.albedo_pages[p][y:y + h, x:x + w], db.normal_pages[p][y:y + h, x:x + w]))
    page_size = int(db.params.get("page_size", 4096))
    out = []
    for _ in range(levels):
        crops = [halve(a, n) for a, n in crops]
        sizes = np.array([[a.shape[1], a.shape[0]] for a, _ in crops], np.int64).reshape(-1, 2)
        order = np.argsort(-sizes[:, 1], kind="stable")
        packing = pack_shelves(sizes[order], page_size, gutter=1)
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
        for record in np.flatnonzero(db.mirrored & (db.page >= 0)):  # U flipped, as in the baker
            src = int(db.source[record])
            page[record] = page[src]
            u0, v0, u1, v1 = uv[src]
            uv[record] = (u1, v0, u0, v1)
        out.append(LodLevel(albedo_pages, normal_pages, page, uv))
    db._lod_levels = out
    return out
