"""Shading of G-buffer images (albedo + region, normal + depth) into colours.

Used to compare polygon renders and impostor renders on the same terms:
``colour = albedo * palette[region] * (ambient + diffuse * max(0, N.L))``.
"""

from __future__ import annotations

import numpy as np

DEFAULT_PALETTE = np.array(
    [[0.87, 0.67, 0.53], [0.25, 0.16, 0.09], [0.20, 0.42, 0.80], [0.22, 0.24, 0.32], [0.12, 0.09, 0.07]],
    dtype=np.float32,
)
DEFAULT_LIGHT = np.array([0.4, 0.8, 0.45])


def decode_normals(normal_rgba: np.ndarray) -> np.ndarray:
    """Unit normals (..., 3) float32 from the RGB of (..., 4) uint8."""
    n = normal_rgba[..., :3].astype(np.float32) / 255.0 * 2.0 - 1.0
    length = np.linalg.norm(n, axis=-1, keepdims=True)
    return n / np.maximum(length, 1e-6)


def shade(albedo_rgba: np.ndarray, normal_rgba: np.ndarray, palette: np.ndarray = DEFAULT_PALETTE,
          light: np.ndarray = DEFAULT_LIGHT, ambient: float = 0.35, diffuse: float = 0.65) -> np.ndarray:
    """Colours (..., 3) float32 in [0, 1]; empty pixels (alpha 0) are black.

    albedo_rgba, normal_rgba : (..., 4) uint8 G-buffer images.
    palette : (regions, 3) colours; regions beyond it use white.
    light : (3,) direction towards the light (normalised here).
    """
    region = albedo_rgba[..., 3].astype(np.int64) - 1
    full = np.concatenate([np.asarray(palette, np.float32), np.ones((256, 3), np.float32)])[: 256]
    colour = albedo_rgba[..., :3].astype(np.float32) / 255.0 * full[np.clip(region, 0, 255)]
    l_dir = np.asarray(light, dtype=np.float32)
    l_dir = l_dir / np.linalg.norm(l_dir)
    lit = ambient + diffuse * np.maximum(decode_normals(normal_rgba) @ l_dir, 0.0)
    out = np.clip(colour * lit[..., None], 0.0, 1.0)
    out[region < 0] = 0.0
    return out
