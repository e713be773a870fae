"""Palettes: one colour per region for each kind of agent (colour variety by regions)."""

from __future__ import annotations

import numpy as np

SKIN = np.array([[0.96, 0.80, 0.69], [0.87, 0.67, 0.53], [0.72, 0.52, 0.38], [0.55, 0.38, 0.26],
                 [0.38, 0.26, 0.18]])
HAIR = np.array([[0.10, 0.07, 0.05], [0.25, 0.16, 0.09], [0.45, 0.30, 0.15], [0.75, 0.62, 0.38],
                 [0.55, 0.55, 0.55]])


def make_palettes(count: int, regions: int, seed: int = 0) -> np.ndarray:
    """(count, regions, 3) float32 colours: skin and hair from natural tones, clothes from varied hues.

    Regions follow the walker's order (skin, hair, shirt, trousers, shoes);
    further regions get random colours.
    """
    rng = np.random.default_rng(seed)
    out = rng.uniform(0.1, 0.9, size=(count, regions, 3))
    if regions > 0:
        out[:, 0] = SKIN[rng.integers(0, len(SKIN), count)]
    if regions > 1:
        out[:, 1] = HAIR[rng.integers(0, len(HAIR), count)]
    if regions > 2:  # shirts: saturated hues
        hue = rng.uniform(0, 1, count)
        out[:, 2] = _hsv(hue, rng.uniform(0.25, 0.7, count), rng.uniform(0.4, 0.9, count))
    if regions > 3:  # trousers: dark, low saturation
        out[:, 3] = _hsv(rng.uniform(0, 1, count), rng.uniform(0.1, 0.5, count), rng.uniform(0.15, 0.5, count))
    if regions > 4:  # shoes: near black or brown
        out[:, 4] = _hsv(rng.uniform(0.02, 0.1, count), rng.uniform(0.2, 0.7, count), rng.uniform(0.05, 0.35, count))
    return out.astype(np.float32)


def _hsv(h: np.ndarray, s: np.ndarray, v: np.ndarray) -> np.ndarray:
    i = np.floor(h * 6).astype(int) % 6
    f = h * 6 - np.floor(h * 6)
    p, q, t = v * (1 - s), v * (1 - f * s), v * (1 - (1 - f) * s)
    table = np.stack([np.stack(c, 1) for c in ((v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q))])
    return table[i, np.arange(len(h))]
