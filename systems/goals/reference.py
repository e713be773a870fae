"""Plain numpy references of the goals kernels, for tests."""

from __future__ import annotations

import heapq
import math

import numpy as np

from engine.city.walls import MOVES


def distance_field(walkable: np.ndarray, cost: np.ndarray, blocked: np.ndarray, goal_i: int, goal_j: int,
                   cell: float) -> np.ndarray:
    """Bellman-Ford style relaxation until nothing changes (slow, obvious)."""
    nz, nx = walkable.shape
    dist = np.full((nz, nx), np.inf)
    if not walkable[goal_i, goal_j]:
        return dist.astype(np.float32)
    dist[goal_i, goal_j] = 0.0
    pad = np.pad(walkable, 1)
    padded_cost = np.pad(cost.astype(np.float64), 1, constant_values=1.0)
    changed = True
    while changed:
        changed = False
        padded = np.pad(dist, 1, constant_values=np.inf)
        best = dist.copy()
        for k, (di, dj) in enumerate(MOVES):
            open_move = ((blocked >> k) & 1) == 0  # the move between (i, j) and (i + di, j + dj), either way
            shifted = padded[1 + di:1 + di + nz, 1 + dj:1 + dj + nx]
            ok = pad[1 + di:1 + di + nz, 1 + dj:1 + dj + nx] & walkable & open_move
            if di and dj:
                ok &= pad[1 + di:1 + di + nz, 1:1 + nx] & pad[1:1 + nz, 1 + dj:1 + dj + nx]
            mean = 0.5 * (cost + padded_cost[1 + di:1 + di + nz, 1 + dj:1 + dj + nx])
            step = (math.sqrt(2.0) if di and dj else 1.0) * cell * mean
            candidate = np.where(ok, shifted + step, np.inf)
            best = np.minimum(best, candidate)
        if (best < dist - 1e-9).any():
            dist, changed = best, True
    return dist.astype(np.float32)


def distance_field_heap(walkable: np.ndarray, cost: np.ndarray, blocked: np.ndarray, goal_i: int, goal_j: int,
                        cell: float) -> np.ndarray:
    """The textbook Dijkstra, with a binary heap, on the kernel's own float64 sums (a move's two float32 costs
    added in float32, as numba adds them): the kernel's bucket queue must give this bit for bit."""
    nz, nx = walkable.shape
    dist = np.full((nz, nx), np.inf)
    if not walkable[goal_i, goal_j]:
        return dist.astype(np.float32)
    dist[goal_i, goal_j] = 0.0
    heap = [(0.0, goal_i, goal_j)]
    while heap:
        d, i, j = heapq.heappop(heap)
        if d > dist[i, j]:
            continue
        for k, (di, dj) in enumerate(MOVES):
            a, b = i + di, j + dj
            if not (0 <= a < nz and 0 <= b < nx) or not walkable[a, b] or (int(blocked[i, j]) >> k) & 1:
                continue
            if di and dj and not (walkable[i + di, j] and walkable[i, j + dj]):
                continue
            pair = float(np.float32(cost[i, j]) + np.float32(cost[a, b]))
            nd = d + (math.sqrt(2.0) if di and dj else 1.0) * cell * 0.5 * pair
            if nd < dist[a, b]:
                dist[a, b] = nd
                heapq.heappush(heap, (nd, a, b))
    return dist.astype(np.float32)


def descent_headings(dist: np.ndarray, walkable: np.ndarray, blocked: np.ndarray) -> np.ndarray:
    """Heading (rad, float32) to each cell's lowest neighbour by an allowed move (any move on the grid that
    ``blocked`` does not refuse, diagonals not cutting a corner; the first of equals), NaN where none is lower."""
    nz, nx = dist.shape
    out = np.full((nz, nx), np.nan, np.float32)
    for i in range(nz):
        for j in range(nx):
            best, way = dist[i, j], None
            for k, (di, dj) in enumerate(MOVES):
                a, b = i + di, j + dj
                if not (0 <= a < nz and 0 <= b < nx) or (int(blocked[i, j]) >> k) & 1:
                    continue
                if di and dj and not (walkable[i + di, j] and walkable[i, j + dj]):
                    continue
                if dist[a, b] < best:
                    best, way = dist[a, b], (di, dj)
            if way is not None:
                out[i, j] = math.atan2(way[1], way[0]) % (2.0 * math.pi)
    return out


def arrival_distances(ids, goal, arrival, spread):
    """Each agent's arrival distance (n,) float64, as the kernel's ``arrival_distance``."""
    u = np.mod(np.mod(np.asarray(ids) * 0.6180339887498949 + np.asarray(goal) * 0.7548776662466927, 1.0) + 1.0, 1.0)
    return arrival + spread * u


def steer(position, bearing, goal, ids, goals_xz, headings, rules, velocity, speed, waited):
    """The kernel's steering (``headings`` a HeadingField, ``rules`` GoalRules): returns (new bearing (n,)
    float32, arrived (n,) uint8 codes, waited (n,) float32)."""
    way, values, x0, z0, inv_cell = headings
    arrival, spread, max_turn, dt, patience, slow_fraction = rules
    x, z = position[:, 0].astype(np.float64), position[:, 2].astype(np.float64)
    gx, gz = goals_xz[goal, 0], goals_xz[goal, 1]
    reach = arrival_distances(ids, goal, arrival, spread)
    slow = np.hypot(velocity[:, 0].astype(np.float64), velocity[:, 1].astype(np.float64)) < slow_fraction * speed
    wait = np.where(slow, waited.astype(np.float64) + dt, 0.0)
    arrived = np.where((x - gx) ** 2 + (z - gz) ** 2 < reach * reach, 1, np.where(wait > patience, 2, 0))
    waited = np.where(arrived != 0, 0.0, wait).astype(np.float32)
    fi, fj = (z - z0) * inv_cell, (x - x0) * inv_cell
    nz, nx = way.shape[1:]
    inside = (fi >= 0) & (fj >= 0) & (fi.astype(np.int64) < nz) & (fj.astype(np.int64) < nx)
    desired = np.full(len(x), np.nan)
    ii, jj = fi.astype(np.int64), fj.astype(np.int64)
    for r in np.flatnonzero(inside):  # each agent's cell's way, its heading if the field holds one
        w = int(way[goal[r], ii[r], jj[r]])
        desired[r] = values[w] if w < len(values) else np.nan
    direct = np.mod(np.arctan2(gx - x, gz - z), 2 * np.pi)
    desired = np.where(np.isfinite(desired), desired, direct)
    delta = desired - bearing.astype(np.float64)
    delta = np.where(delta > np.pi, delta - 2 * np.pi, np.where(delta < -np.pi, delta + 2 * np.pi, delta))
    new = (bearing.astype(np.float64) + np.clip(delta, -max_turn, max_turn)).astype(np.float32)
    two_pi = np.float32(2 * np.pi)
    new = np.where(new < 0, new + two_pi, np.where(new >= two_pi, new - two_pi, new)).astype(np.float32)
    new[(new >= two_pi) | (new < 0)] = 0.0
    return new.astype(np.float32), arrived.astype(np.uint8), waited
