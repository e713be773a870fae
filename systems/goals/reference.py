"""Plain numpy references of the goals kernels, for tests."""

from __future__ import annotations

import math

import numpy as np


def distance_field(walkable: np.ndarray, goal_i: int, goal_j: int, cell: float) -> np.ndarray:
    """Bellman-Ford style relaxation until nothing changes (slow, obvious)."""
    nz, nx = walkable.shape
    dist = np.full((nz, nx), np.inf)
    if not walkable[goal_i, goal_j]:
        return dist.astype(np.float32)
    dist[goal_i, goal_j] = 0.0
    pad = np.pad(walkable, 1)
    changed = True
    while changed:
        changed = False
        padded = np.pad(dist, 1, constant_values=np.inf)
        best = dist.copy()
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                if di == dj == 0:
                    continue
                shifted = padded[1 + di:1 + di + nz, 1 + dj:1 + dj + nx]
                ok = pad[1 + di:1 + di + nz, 1 + dj:1 + dj + nx] & walkable
                if di and dj:
                    ok &= pad[1 + di:1 + di + nz, 1:1 + nx] & pad[1:1 + nz, 1 + dj:1 + dj + nx]
                step = (math.sqrt(2.0) if di and dj else 1.0) * cell
                candidate = np.where(ok, shifted + step, np.inf)
                best = np.minimum(best, candidate)
        if (best < dist - 1e-9).any():
            dist, changed = best, True
    return dist.astype(np.float32)


def steer(position, heading, goal, goals_xz, field, x0, z0, inv_cell, arrival, max_turn):
    """Returns (new heading (n,) float32, arrived (n,) bool)."""
    x, z = position[:, 0].astype(np.float64), position[:, 2].astype(np.float64)
    gx, gz = goals_xz[goal, 0], goals_xz[goal, 1]
    arrived = (x - gx) ** 2 + (z - gz) ** 2 < arrival * arrival
    fi, fj = (z - z0) * inv_cell, (x - x0) * inv_cell
    nz, nx = field.shape[1:]
    inside = (fi >= 0) & (fj >= 0) & (fi.astype(np.int64) < nz) & (fj.astype(np.int64) < nx)
    desired = np.full(len(x), np.nan)
    ii, jj = fi.astype(np.int64), fj.astype(np.int64)
    desired[inside] = field[goal[inside], ii[inside], jj[inside]]
    direct = np.mod(np.arctan2(gx - x, gz - z), 2 * np.pi)
    desired = np.where(np.isfinite(desired), desired, direct)
    delta = desired - heading.astype(np.float64)
    delta = np.where(delta > np.pi, delta - 2 * np.pi, np.where(delta < -np.pi, delta + 2 * np.pi, delta))
    new = (heading.astype(np.float64) + np.clip(delta, -max_turn, max_turn)).astype(np.float32)
    two_pi = np.float32(2 * np.pi)
    new = np.where(new < 0, new + two_pi, np.where(new >= two_pi, new - two_pi, new)).astype(np.float32)
    new[(new >= two_pi) | (new < 0)] = 0.0
    return np.where(arrived, heading, new).astype(np.float32), arrived
