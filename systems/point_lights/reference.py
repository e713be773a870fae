"""Plain numpy reference of the point-light gather: every light, no binning, no range cutoff."""

from __future__ import annotations

import numpy as np

from systems.point_lights.kernels import LUMA, NEAR


def gather_reference(position: np.ndarray, lift: float, packed: np.ndarray) -> dict[str, np.ndarray]:
    """Sums over all lights at ``position + (0, lift, 0)``.

    Returns ``lamps`` (n, 3) the full sum with no cutoff, ``left_out`` (n, 3)
    the part from lights beyond their range (what the binned kernel may
    miss), and ``key_direction`` / ``key_colour`` (n, 3), the dominant
    diffuse direction and its colour over the lights within range (the
    kernel's definition; up and 0 when there is none).
    """
    p = np.asarray(position, np.float64) + [0.0, lift, 0.0]
    rows = np.asarray(packed, np.float64)
    n = len(p)
    out = {k: np.zeros((n, 3)) for k in ("lamps", "left_out", "key_direction", "key_colour")}
    out["key_direction"][:, 1] = 1.0
    if len(rows) == 0 or n == 0:
        return out
    offset = rows[None, :, 0:3] - p[:, None]  # (n, m, 3)
    d2 = (offset ** 2).sum(axis=2)
    d = np.sqrt(d2)
    att = 1.0 / (rows[None, :, 7] + rows[None, :, 11] * d + rows[None, :, 12] * d2)
    contribution = att[:, :, None] * (rows[:, 4:7] + rows[:, 8:11])[None]
    inside = d2 < rows[None, :, 3] ** 2
    out["lamps"] = contribution.sum(axis=1)
    out["left_out"] = (contribution * ~inside[:, :, None]).sum(axis=1)
    diffuse = np.where(inside[:, :, None], att[:, :, None] * rows[None, :, 8:11], 0.0)  # (n, m, 3)
    weight = diffuse @ np.asarray(LUMA)  # (n, m)
    unit = offset / np.maximum(d, NEAR)[:, :, None]
    v = (weight[:, :, None] * unit).sum(axis=1)
    length, total = np.linalg.norm(v, axis=1), weight.sum(axis=1)
    has = (length > 1e-12) & (total > 1e-12)
    out["key_direction"][has] = v[has] / length[has, None]
    out["key_colour"][has] = np.minimum(length[has] / total[has], 1.0)[:, None] * diffuse.sum(axis=1)[has]
    return out
