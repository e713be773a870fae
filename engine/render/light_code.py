"""An agent's point light packed into three 32-bit words for the draw (the ``lamp_code`` instance attribute).

Nine floats per agent (the flat sum, the key light's colour and direction)
would be nine flat varyings in every crowd program, and on a software
rasteriser each costs per triangle; packed they are three, decoded in the
fragment shader (``shaders/light_code.glsl``):

- word 0: ``lamp_light`` RGB as RGB9E5 (9-bit mantissas, a 5-bit exponent
  shared by the three, as GL's shared-exponent textures: error at most
  2^-9 of the largest channel, values below 2^-24 are 0, above 65408
  clamped);
- word 1: ``key_light_colour`` RGB9E5;
- word 2: ``key_light_direction`` octahedral, two 16-bit signed normalised
  coordinates (angle error below 0.01 degree).

:func:`encode_rgb9e5` / :func:`encode_octahedral` are numba scalar helpers
the gather calls; :func:`decode` is the numpy reference of the GLSL.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

MANTISSA_BITS, EXPONENT_BIAS, MAX_EXPONENT = 9, 15, 31
MAX_RGB9E5 = (511.0 / 512.0) * 2.0 ** (MAX_EXPONENT - EXPONENT_BIAS)


@nb.njit(cache=True, inline="always")
def encode_rgb9e5(r, g, b):
    """RGB9E5 bits (as int32) of a colour; negatives and NaN count as 0, values above MAX_RGB9E5 are clamped."""
    r = min(max(r, 0.0), MAX_RGB9E5) if r == r else 0.0
    g = min(max(g, 0.0), MAX_RGB9E5) if g == g else 0.0
    b = min(max(b, 0.0), MAX_RGB9E5) if b == b else 0.0
    top = max(r, g, b)
    if top < 2.0 ** (-EXPONENT_BIAS - MANTISSA_BITS):
        return np.int32(0)
    exponent = max(-EXPONENT_BIAS - 1, math.frexp(top)[1] - 1) + 1 + EXPONENT_BIAS  # frexp: floor(log2) + 1, exact
    scale = math.ldexp(1.0, exponent - EXPONENT_BIAS - MANTISSA_BITS)
    if int(top / scale + 0.5) >= 512:
        exponent += 1
        scale *= 2.0
    inverse = 1.0 / scale  # a power of two: exact
    mr = int(r * inverse + 0.5)
    mg = int(g * inverse + 0.5)
    mb = int(b * inverse + 0.5)
    bits = mr | (mg << 9) | (mb << 18) | (exponent << 27)
    return np.int32(bits - (1 << 32) if bits >= (1 << 31) else bits)


@nb.njit(cache=True, inline="always")
def octahedral_uv(x, y, z):
    """Octahedral coordinates (u, v) in [-1, 1] of a direction (+Y the pole; zero or NaN: +Y), as GLSL's
    ``octahedral_unit`` decodes them."""
    s = abs(x) + abs(y) + abs(z)
    if not s > 0.0:
        x, y, z, s = 0.0, 1.0, 0.0, 1.0
    u, v = x / s, z / s
    if y < 0.0:  # fold the lower half over the diagonals
        u, v = (1.0 - abs(v)) * (1.0 if u >= 0.0 else -1.0), (1.0 - abs(u)) * (1.0 if v >= 0.0 else -1.0)
    return u, v


@nb.njit(cache=True, inline="always")
def unit_from_octahedral_uv(u, v):
    """The unit direction (x, y, z) of octahedral coordinates: the scalar twin of :func:`unit_from_octahedral`."""
    y = 1.0 - abs(u) - abs(v)
    if y < 0.0:
        u, v = (1.0 - abs(v)) * (1.0 if u >= 0.0 else -1.0), (1.0 - abs(u)) * (1.0 if v >= 0.0 else -1.0)
    length = math.sqrt(u * u + y * y + v * v)
    return u / length, y / length, v / length


@nb.njit(cache=True, inline="always")
def encode_octahedral(x, y, z):
    """Two 16-bit signed normalised octahedral coordinates of a unit vector, as int32 bits (u low, v high)."""
    u, v = octahedral_uv(x, y, z)
    qu = int(math.floor(min(max(u, -1.0), 1.0) * 32767.0 + 0.5)) & 0xFFFF
    qv = int(math.floor(min(max(v, -1.0), 1.0) * 32767.0 + 0.5)) & 0xFFFF
    bits = qu | (qv << 16)
    return np.int32(bits - (1 << 32) if bits >= (1 << 31) else bits)


def decode(code: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reference of ``light_code.glsl``: (n, 3) int32 words -> lamp_light, key_colour, key_direction (n, 3)."""
    words = np.asarray(code).astype(np.int64) & 0xFFFFFFFF

    def rgb(w):
        scale = np.exp2((w >> 27).astype(np.float64) - EXPONENT_BIAS - MANTISSA_BITS)
        return np.stack([w & 511, (w >> 9) & 511, (w >> 18) & 511], axis=-1) * scale[..., None]

    w = words[..., 2]
    u = ((w & 0xFFFF) ^ 0x8000) - 0x8000
    v = (((w >> 16) & 0xFFFF) ^ 0x8000) - 0x8000
    direction = unit_from_octahedral(np.maximum(u / 32767.0, -1.0), np.maximum(v / 32767.0, -1.0))
    return rgb(words[..., 0]), rgb(words[..., 1]), direction


def unit_from_octahedral(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Reference of GLSL ``octahedral_unit``: octahedral coordinates (...) in [-1, 1] -> unit directions (..., 3)."""
    u, v = np.asarray(u, np.float64), np.asarray(v, np.float64)
    y = 1.0 - np.abs(u) - np.abs(v)
    fold = y < 0
    u, v = (np.where(fold, (1.0 - np.abs(v)) * np.where(u >= 0, 1.0, -1.0), u),
            np.where(fold, (1.0 - np.abs(u)) * np.where(v >= 0, 1.0, -1.0), v))
    direction = np.stack([u, y, v], axis=-1)
    return direction / np.linalg.norm(direction, axis=-1, keepdims=True)
