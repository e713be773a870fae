"""Image error metrics over a mask: PSNR and SSIM.

Both compare colour images (h, w, 3) in [0, 1] over the pixels of ``mask``
(the character's pixels: the union of what either image covers), so a
small character on a large empty background is not flattered.
"""

from __future__ import annotations

import numpy as np

PSNR_CAP = 99.0  # reported for identical images (infinite PSNR)


def psnr(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    """Peak signal-to-noise ratio in dB over ``mask`` (h, w) bool; ``PSNR_CAP`` if equal, nan if mask is empty."""
    if not mask.any():
        return float("nan")
    mse = float(np.mean((a[mask].astype(np.float64) - b[mask].astype(np.float64)) ** 2))
    return PSNR_CAP if mse == 0.0 else float(min(PSNR_CAP, 10.0 * np.log10(1.0 / mse)))


def _box(image: np.ndarray, radius: int) -> np.ndarray:
    """Mean over a (2r+1)^2 window, edges padded by reflection."""
    padded = np.pad(image, radius, mode="reflect")
    c = np.cumsum(np.cumsum(padded, axis=0), axis=1)
    c = np.pad(c, ((1, 0), (1, 0)))
    k = 2 * radius + 1
    return (c[k:, k:] - c[:-k, k:] - c[k:, :-k] + c[:-k, :-k]) / (k * k)


def ssim(a: np.ndarray, b: np.ndarray, mask: np.ndarray, radius: int = 3) -> float:
    """Mean structural similarity of the luminance over ``mask`` (7 x 7 box windows); nan if mask is empty."""
    if not mask.any():
        return float("nan")
    weights = np.array([0.299, 0.587, 0.114])
    x, y = a.astype(np.float64) @ weights, b.astype(np.float64) @ weights
    c1, c2 = 0.01**2, 0.03**2
    mx, my = _box(x, radius), _box(y, radius)
    vx = _box(x * x, radius) - mx * mx
    vy = _box(y * y, radius) - my * my
    cxy = _box(x * y, radius) - mx * my
    s = ((2 * mx * my + c1) * (2 * cxy + c2)) / ((mx * mx + my * my + c1) * (vx + vy + c2))
    return float(s[mask].mean())
