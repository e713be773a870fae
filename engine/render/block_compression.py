"""S3TC block encoders (numba) for BC2 and BC3 pages, and plain numpy decoders (the tests' reference).

A 4 x 4 block of texels becomes 16 bytes: an alpha half and a colour half.

- Colour (the BC1 half, always its 4-colour mode inside BC2/BC3): two
  RGB565 endpoints and a 2-bit index per texel into c0, c1, (2 c0 + c1) / 3,
  (c0 + 2 c1) / 3. Endpoints from the block's principal axis (the extremes
  of the texels projected on it), then two least-squares refits given the
  indices, keeping whichever gives the least squared error.
- BC2 alpha: 4 bits per texel, explicit (ids stored as 17 k stay exact).
- BC3 alpha: two 8-bit endpoints and a 3-bit index per texel; the 8-value
  mode (a0 > a1) with the block's extremes for smooth data (the depth in
  the normal pages); ids use a fixed palette instead
  (:func:`palette_alpha_blocks`: 0 and 255 with the 6-value mode's
  interpolants 51 k, which Mesa decodes as 50, 101, 152, 203; the shader
  rounds ``alpha * 5``, so every id comes back).

Texel ``i`` of a block is row ``i // 4``, column ``i % 4`` of the data as
stored (row 0 first); indices are packed least significant bits first.
Encoders take (L, h, w, 4) uint8 with h and w multiples of 4 and return
(L, h/4, w/4, 8) uint8 halves.
"""

from __future__ import annotations

import numba as nb
import numpy as np

_WEIGHTS = np.array([1.0, 0.0, 2.0 / 3.0, 1.0 / 3.0])  # weight of c0 for colour indices 0..3


@nb.njit(cache=True, inline="always")
def _pack565(r, g, b):
    r5 = min(max(int(r * 31.0 / 255.0 + 0.5), 0), 31)
    g6 = min(max(int(g * 63.0 / 255.0 + 0.5), 0), 63)
    b5 = min(max(int(b * 31.0 / 255.0 + 0.5), 0), 31)
    return (r5 << 11) | (g6 << 5) | b5


@nb.njit(cache=True, inline="always")
def _unpack565(c, out):
    r5, g6, b5 = (c >> 11) & 31, (c >> 5) & 63, c & 31
    out[0] = (r5 << 3) | (r5 >> 2)
    out[1] = (g6 << 2) | (g6 >> 4)
    out[2] = (b5 << 3) | (b5 >> 2)


@nb.njit(cache=True)
def _fit(pixels, c0, c1, codes):
    """Indices ``codes`` (16,) for endpoints c0, c1 (565); returns the squared error."""
    e0, e1 = np.empty(3), np.empty(3)
    _unpack565(c0, e0)
    _unpack565(c1, e1)
    palette = np.empty((4, 3))
    for k in range(3):
        palette[0, k] = e0[k]
        palette[1, k] = e1[k]
        palette[2, k] = (2.0 * e0[k] + e1[k]) / 3.0
        palette[3, k] = (e0[k] + 2.0 * e1[k]) / 3.0
    error = 0.0
    for i in range(16):
        best, best_d = 0, 1e30
        for p in range(4):
            d = 0.0
            for k in range(3):
                diff = pixels[i, k] - palette[p, k]
                d += diff * diff
            if d < best_d:
                best, best_d = p, d
        codes[i] = best
        error += best_d
    return error


@nb.njit(cache=True)
def _colour_block(pixels, out):
    """The 8-byte colour half of one block of ``pixels`` (16, 3) float64 into ``out`` (8,) uint8."""
    flat = True
    for i in range(1, 16):
        for k in range(3):
            if pixels[i, k] != pixels[0, k]:
                flat = False
    if flat:  # one colour (an empty block after fill_empty_texels): both endpoints, index 0 everywhere
        c = _pack565(pixels[0, 0], pixels[0, 1], pixels[0, 2])
        out[0], out[1], out[2], out[3] = c & 255, c >> 8, c & 255, c >> 8
        out[4] = out[5] = out[6] = out[7] = 0
        return
    mean = np.zeros(3)
    for i in range(16):
        for k in range(3):
            mean[k] += pixels[i, k] / 16.0
    cov = np.zeros((3, 3))
    for i in range(16):
        for a in range(3):
            for b in range(3):
                cov[a, b] += (pixels[i, a] - mean[a]) * (pixels[i, b] - mean[b])
    axis = np.array([0.57735, 0.57735, 0.57735])
    for _ in range(8):  # power iteration: the principal axis
        nxt = cov @ axis
        norm = np.sqrt(nxt @ nxt)
        if norm < 1e-12:
            break
        axis = nxt / norm
    lo, hi = 1e30, -1e30
    for i in range(16):
        t = (pixels[i, 0] - mean[0]) * axis[0] + (pixels[i, 1] - mean[1]) * axis[1] + (pixels[i, 2] - mean[2]) * axis[2]
        lo, hi = min(lo, t), max(hi, t)
    c0 = _pack565(mean[0] + hi * axis[0], mean[1] + hi * axis[1], mean[2] + hi * axis[2])
    c1 = _pack565(mean[0] + lo * axis[0], mean[1] + lo * axis[1], mean[2] + lo * axis[2])
    codes, trial = np.zeros(16, np.int64), np.zeros(16, np.int64)
    error = _fit(pixels, c0, c1, codes)
    for _ in range(2):  # least-squares endpoints for the chosen indices
        aa = ab = bb = 0.0
        ra, rb = np.zeros(3), np.zeros(3)
        for i in range(16):
            w = _WEIGHTS[codes[i]]
            aa += w * w
            ab += w * (1.0 - w)
            bb += (1.0 - w) * (1.0 - w)
            for k in range(3):
                ra[k] += w * pixels[i, k]
                rb[k] += (1.0 - w) * pixels[i, k]
        det = aa * bb - ab * ab
        if abs(det) < 1e-9:
            break
        n0 = (ra * bb - rb * ab) / det
        n1 = (rb * aa - ra * ab) / det
        t0, t1 = _pack565(n0[0], n0[1], n0[2]), _pack565(n1[0], n1[1], n1[2])
        e = _fit(pixels, t0, t1, trial)
        if e >= error:
            break
        c0, c1, error = t0, t1, e
        codes[:] = trial
    bits = 0
    for i in range(16):
        bits |= codes[i] << (2 * i)
    out[0], out[1], out[2], out[3] = c0 & 255, c0 >> 8, c1 & 255, c1 >> 8
    for k in range(4):
        out[4 + k] = (bits >> (8 * k)) & 255


@nb.njit(cache=True, parallel=True)
def encode_colour(stack, out):
    """Colour halves ``out`` (L, h/4, w/4, 8) uint8 of the rgb of ``stack`` (L, h, w, 4) uint8."""
    layers, by, bx = out.shape[0], out.shape[1], out.shape[2]
    for job in nb.prange(layers * by):
        layer, y = job // by, job % by
        pixels = np.empty((16, 3))
        for x in range(bx):
            for i in range(16):
                for k in range(3):
                    pixels[i, k] = stack[layer, 4 * y + i // 4, 4 * x + i % 4, k]
            _colour_block(pixels, out[layer, y, x])


@nb.njit(cache=True, parallel=True)
def encode_smooth_alpha(stack, out):
    """BC3 alpha halves ``out`` (L, h/4, w/4, 8) of ``stack``'s alpha: the 8-value mode between the block's
    extremes (a0 = max > a1 = min; a flat block uses code 0 only)."""
    layers, by, bx = out.shape[0], out.shape[1], out.shape[2]
    for job in nb.prange(layers * by):
        layer, y = job // by, job % by
        for x in range(bx):
            hi, lo = 0, 255
            for i in range(16):
                a = int(stack[layer, 4 * y + i // 4, 4 * x + i % 4, 3])
                hi, lo = max(hi, a), min(lo, a)
            bits = 0
            if hi > lo:
                for i in range(16):
                    a = float(stack[layer, 4 * y + i // 4, 4 * x + i % 4, 3])
                    best, best_d = 0, 1e30
                    for code in range(8):
                        value = float(hi) if code == 0 else (float(lo) if code == 1 else
                                                             ((8 - code) * hi + (code - 1) * lo) / 7.0)
                        d = abs(a - value)
                        if d < best_d:
                            best, best_d = code, d
                    bits |= best << (3 * i)
            block = out[layer, y, x]
            block[0], block[1] = hi, lo
            for k in range(6):
                block[2 + k] = (bits >> (8 * k)) & 255


@nb.njit(cache=True, parallel=True)
def fill_empty(stack, covered):
    """In place: the rgb of texels not ``covered`` (L, h, w) bool take their 4 x 4 block's mean covered rgb
    (rounded), so a block's colour endpoints span only what is shown; blocks all covered or all empty are left."""
    layers, by, bx = stack.shape[0], stack.shape[1] // 4, stack.shape[2] // 4
    for job in nb.prange(layers * by):
        layer, y = job // by, job % by
        for x in range(bx):
            count = 0
            total = np.zeros(3)
            for i in range(16):
                r, c = 4 * y + i // 4, 4 * x + i % 4
                if covered[layer, r, c]:
                    count += 1
                    for k in range(3):
                        total[k] += stack[layer, r, c, k]
            if count == 0 or count == 16:
                continue
            for i in range(16):
                r, c = 4 * y + i // 4, 4 * x + i % 4
                if not covered[layer, r, c]:
                    for k in range(3):
                        stack[layer, r, c, k] = int(total[k] / count + 0.5)


def fill_empty_reference(stack: np.ndarray, covered: np.ndarray) -> np.ndarray:
    """Plain numpy :func:`fill_empty` (a copy), for the tests."""
    layers, h, w, _ = stack.shape
    blocks = stack.reshape(layers, h // 4, 4, w // 4, 4, 4).astype(np.float64)
    mask = covered.reshape(layers, h // 4, 4, w // 4, 4, 1)
    count = mask.sum(axis=(2, 4), keepdims=True)
    mean = np.floor((blocks * mask).sum(axis=(2, 4), keepdims=True) / np.maximum(count, 1) + 0.5)
    rgb = np.where(mask | (count == 0), blocks[..., :3], mean[..., :3])
    out = stack.copy()
    out[..., :3] = rgb.astype(np.uint8).reshape(layers, h, w, 3)
    return out


def encode_explicit_alpha(alpha: np.ndarray) -> np.ndarray:
    """BC2 alpha halves (L, h/4, w/4, 8): 4 bits per texel, round(a / 17), of ``alpha`` (L, h, w) uint8."""
    layers, h, w = alpha.shape
    nibble = np.round(alpha.astype(np.float64) / 17.0).astype(np.uint8)
    texels = nibble.reshape(layers, h // 4, 4, w // 4, 4).transpose(0, 1, 3, 2, 4).reshape(layers, h // 4, w // 4, 16)
    return (texels[..., 0::2] | (texels[..., 1::2] << 4)).astype(np.uint8)


def palette_alpha_blocks(ids: np.ndarray) -> np.ndarray:
    """BC3 alpha blocks (L, h/4, w/4, 8) uint8 holding ``ids`` (L, h, w) in 0..5 exactly: endpoints 0 and 255
    (a0 <= a1: the 6-value mode, whose interpolants are 51, 102, 153, 204), 3-bit codes, texel 0 first."""
    layers, h, w = ids.shape
    code = np.array([0, 2, 3, 4, 5, 1], np.uint64)[ids]  # id k is 51 k: 0 -> a0, 5 -> a1, 1..4 -> interpolants
    texels = code.reshape(layers, h // 4, 4, w // 4, 4).transpose(0, 1, 3, 2, 4).reshape(layers, h // 4, w // 4, 16)
    bits = (texels << (3 * np.arange(16, dtype=np.uint64))).sum(axis=-1, dtype=np.uint64)
    out = np.zeros((layers, h // 4, w // 4, 8), np.uint8)
    out[..., 1] = 255
    for k in range(6):
        out[..., 2 + k] = ((bits >> np.uint64(8 * k)) & np.uint64(0xFF)).astype(np.uint8)
    return out


def encode(stack: np.ndarray, alpha: str) -> np.ndarray:
    """BC2 (``alpha`` "explicit") or BC3 ("smooth", or "palette": alpha holds ids 0..5 on the fixed palette)
    blocks (L, h/4, w/4, 16) uint8 of ``stack`` (L, h, w, 4) uint8."""
    layers, h, w, _ = stack.shape
    if h % 4 or w % 4:
        raise ValueError(f"block compression needs sizes that are multiples of 4, got {w} x {h}")
    stack = np.ascontiguousarray(stack, np.uint8)
    out = np.zeros((layers, h // 4, w // 4, 16), np.uint8)
    colour = np.zeros((layers, h // 4, w // 4, 8), np.uint8)
    encode_colour(stack, colour)
    out[..., 8:] = colour
    if alpha == "explicit":
        out[..., :8] = encode_explicit_alpha(stack[..., 3])
    elif alpha == "palette":
        out[..., :8] = palette_alpha_blocks(stack[..., 3])
    elif alpha == "smooth":
        half = np.zeros((layers, h // 4, w // 4, 8), np.uint8)
        encode_smooth_alpha(stack, half)
        out[..., :8] = half
    else:
        raise ValueError(f"alpha must be 'explicit', 'smooth' or 'palette', got {alpha!r}")
    return out


# -- plain numpy decoders: the reference the tests hold the encoders and the GL driver to -----------------------
def _blocks_to_texels(values: np.ndarray) -> np.ndarray:
    """(L, by, bx, 16, ...) per-texel values -> (L, 4 by, 4 bx, ...)."""
    layers, by, bx = values.shape[:3]
    tail = values.shape[4:]
    return values.reshape(layers, by, bx, 4, 4, *tail).swapaxes(2, 3).reshape(layers, 4 * by, 4 * bx, *tail)


def decode_colour(blocks: np.ndarray) -> np.ndarray:
    """(L, h, w, 3) float64 rgb of colour halves (L, by, bx, 8), the 4-colour mode."""
    c = blocks.astype(np.uint32)
    ends = []
    for word in (c[..., 0] | (c[..., 1] << 8), c[..., 2] | (c[..., 3] << 8)):
        r5, g6, b5 = (word >> 11) & 31, (word >> 5) & 63, word & 31
        ends.append(np.stack([(r5 << 3) | (r5 >> 2), (g6 << 2) | (g6 >> 4), (b5 << 3) | (b5 >> 2)], -1).astype(float))
    e0, e1 = ends
    palette = np.stack([e0, e1, (2 * e0 + e1) / 3, (e0 + 2 * e1) / 3], axis=-2)  # (L, by, bx, 4, 3)
    bits = c[..., 4] | (c[..., 5] << 8) | (c[..., 6] << 16) | (c[..., 7] << 24)
    codes = (bits[..., None] >> (2 * np.arange(16, dtype=np.uint32))) & 3  # (L, by, bx, 16)
    texels = np.take_along_axis(palette, codes[..., None].astype(np.int64).repeat(3, -1), axis=-2)
    return _blocks_to_texels(texels)


def decode_explicit_alpha(blocks: np.ndarray) -> np.ndarray:
    """(L, h, w) uint8 alpha of BC2 alpha halves (L, by, bx, 8)."""
    low, high = blocks & 15, blocks >> 4
    nibbles = np.stack([low, high], axis=-1).reshape(*blocks.shape[:3], 16)
    return _blocks_to_texels(nibbles.astype(np.uint8) * 17)


def decode_interpolated_alpha(blocks: np.ndarray) -> np.ndarray:
    """(L, h, w) float64 alpha of BC3 alpha halves (L, by, bx, 8), both modes."""
    a0, a1 = blocks[..., 0].astype(float), blocks[..., 1].astype(float)
    bits = np.zeros(blocks.shape[:3], np.uint64)
    for k in range(6):
        bits |= blocks[..., 2 + k].astype(np.uint64) << np.uint64(8 * k)
    codes = ((bits[..., None] >> (3 * np.arange(16, dtype=np.uint64))) & np.uint64(7)).astype(np.int64)
    eight = a0 > a1
    table = np.zeros((*blocks.shape[:3], 8))
    table[..., 0], table[..., 1] = a0, a1
    for i in range(2, 8):
        table[..., i] = np.where(eight, ((8 - i) * a0 + (i - 1) * a1) / 7, 0.0)
    for i in range(2, 6):
        table[..., i] = np.where(eight, table[..., i], ((6 - i) * a0 + (i - 1) * a1) / 5)
    table[..., 6] = np.where(eight, table[..., 6], 0.0)
    table[..., 7] = np.where(eight, table[..., 7], 255.0)
    return _blocks_to_texels(np.take_along_axis(table, codes, axis=-1))
