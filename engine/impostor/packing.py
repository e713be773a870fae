"""Tight packing of cropped sample images into atlas pages.

Next-fit shelves: rectangles are placed left to right on a shelf as tall as
its first rectangle, a new shelf opens when the row is full, a new page when
the page is. Callers order the rectangles (texture group first, then by
decreasing height inside each run of similar samples) so that each
texture group fills consecutive pages and shelves waste little.

Every rectangle is surrounded by ``gutter`` empty pixels inside its slot, so
filtering never bleeds one sample into another. With ``align`` 4 every slot
starts and ends on a multiple of 4 pixels, so no 4 x 4 block of a
compressed page (engine/render/atlas_formats.py) holds two samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from engine.errors import InvalidValueError

BLOCK = 4  # pixels: slots start and end on compression blocks (engine/render/atlas_formats.py)


@dataclass
class Packing:
    """Result of :func:`pack_shelves` for n rectangles."""

    page: np.ndarray  # (n,) int32
    x: np.ndarray  # (n,) int32, left of the image (inside the gutter)
    y: np.ndarray  # (n,) int32, bottom of the image (inside the gutter)
    width: int  # page width, pixels
    heights: list[int]  # height of each page, pixels (the last one trimmed)


def pack_shelves(sizes: np.ndarray, page_size: int = 4096, gutter: int = 1, align: int = 1) -> Packing:
    """Place rectangles ``sizes`` (n, 2) = (width, height) in the given order, each slot (rectangle and gutter)
    rounded up to a multiple of ``align`` pixels.

    The page width is the smallest power of two (>= 64) that holds the
    total area in one page, capped at ``page_size``; pages are at most
    ``page_size`` high and the last is trimmed to the rows it uses.
    """
    sizes = np.asarray(sizes, dtype=np.int64).reshape(-1, 2)
    if page_size < 1 or gutter < 0 or align < 1 or page_size % align:
        raise InvalidValueError(f"page_size must be >= 1 and a multiple of align >= 1, gutter >= 0; got "
                                f"{page_size}, {align}, {gutter}")
    slots = -(-(sizes + 2 * gutter) // align) * align
    if (sizes < 1).any():
        raise InvalidValueError("every rectangle must be at least 1 x 1 pixel")
    if (slots > page_size).any():
        raise InvalidValueError(f"a rectangle with its gutter exceeds the page size {page_size}")
    area = int((slots[:, 0] * slots[:, 1]).sum())
    width = 64
    widest = int(slots[:, 0].max()) if len(slots) else 0
    while width < page_size and (width * width < 1.15 * area or width < widest):
        width *= 2
    width = min(width, page_size)
    n = len(sizes)
    page, x, y = np.zeros(n, np.int32), np.zeros(n, np.int32), np.zeros(n, np.int32)
    heights: list[int] = []
    current, cx, shelf_y, shelf_h = 0, 0, 0, 0
    for i in range(n):
        w, h = int(slots[i, 0]), int(slots[i, 1])
        if cx + w > width:  # next shelf
            shelf_y, cx, shelf_h = shelf_y + shelf_h, 0, 0
        if shelf_y + max(shelf_h, h) > page_size:  # next page; the open shelf stays on this one
            heights.append(shelf_y + shelf_h)
            current, cx, shelf_y, shelf_h = current + 1, 0, 0, 0
        page[i], x[i], y[i] = current, cx + gutter, shelf_y + gutter
        cx += w
        shelf_h = max(shelf_h, h)
    heights.append(shelf_y + shelf_h if n else 0)
    return Packing(page, x, y, width, heights)


def overlaps(packing: Packing, sizes: np.ndarray, gutter: int = 1) -> bool:
    """Whether any two slots (image plus gutter) intersect; a check for tests."""
    sizes = np.asarray(sizes, dtype=np.int64)
    x0, y0 = packing.x - gutter, packing.y - gutter
    x1, y1 = packing.x + sizes[:, 0] + gutter, packing.y + sizes[:, 1] + gutter
    order = np.lexsort((x0, packing.page))
    for a_i, a in enumerate(order):
        for b in order[a_i + 1:]:
            if packing.page[b] != packing.page[a]:
                break
            if x0[b] >= x1[a]:  # sorted by left edge: no later slot on this page can reach back
                break
            if y0[b] < y1[a] and y0[a] < y1[b]:
                return True
    return False
