"""Shading of G-buffer images (albedo + region, normal + depth) into colours, with the engine's light.

Used to compare polygon renders and impostor renders on the same terms as
the crowd is drawn: ``colour = albedo * palette[region]``, lit by
:meth:`engine.render.lighting.Sunlight.shade` (the reference of the
shaders' lighting snippet).
"""

from __future__ import annotations

import numpy as np

from engine.render.lighting import Sunlight

DEFAULT_PALETTE = np.array(
    [[0.87, 0.67, 0.53], [0.25, 0.16, 0.09], [0.20, 0.42, 0.80], [0.22, 0.24, 0.32], [0.12, 0.09, 0.07]],
    dtype=np.float32,
)


def decode_normals(normal_rgba: np.ndarray) -> np.ndarray:
    """Unit normals (..., 3) float32 from the RGB of (..., 4) uint8."""
    n = normal_rgba[..., :3].astype(np.float32) / 255.0 * 2.0 - 1.0
    length = np.linalg.norm(n, axis=-1, keepdims=True)
    return n / np.maximum(length, 1e-6)


def shade(albedo_rgba: np.ndarray, normal_rgba: np.ndarray, palette: np.ndarray = DEFAULT_PALETTE,
          light: Sunlight | None = None) -> np.ndarray:
    """Colours (..., 3) float32 in [0, 1]; empty pixels (alpha 0) are black.

    albedo_rgba, normal_rgba : (..., 4) uint8 G-buffer images.
    palette : (regions, 3) colours; regions beyond it use white.
    light : the scene light (default: the engine's default sun).
    """
    light = light or Sunlight()
    region = albedo_rgba[..., 3].astype(np.int64) - 1
    full = np.concatenate([np.asarray(palette, np.float32), np.ones((256, 3), np.float32)])[: 256]
    colour = albedo_rgba[..., :3].astype(np.float32) / 255.0 * full[np.clip(region, 0, 255)]
    out = np.clip(light.shade(colour, decode_normals(normal_rgba)), 0.0, 1.0).astype(np.float32)
    out[region < 0] = 0.0
    return out
