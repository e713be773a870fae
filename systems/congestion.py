"""Congestion: routes that go round crowds, after Treuille, Cooper and Popovic's continuum crowds (2006).

With one static flow field per goal, everyone bound for a goal takes the
same shortest streets: where two such streams cross, a knot forms and
keeps being fed, and over minutes the knots grow into jams. Here each
goal's field is recomputed in turn (all of them once every
``NavigationSettings.reroute`` s, ``reroute_batch`` at a time, in
parallel, so no frame pays for all and any thread count gives the same crowd) with the cost of a metre raised by
how much the crowd there slows walking: the local density rho (agents
per walkable m^2 over a square about ``WINDOW`` m a side) gives
Weidmann's walking speed ``v(rho) = v0 (1 - exp(-gamma (1/rho -
1/rho_max)))`` (v0 cancels), and a cell costs ``1 + congestion (v0 /
v(rho) - 1)`` times its static cost, v0 / v(rho) at most
``MAX_SLOWDOWN`` (a standing crowd stays passable, at a price). The
Goals system steers along the new headings and the inter-collision
steering scores directions by the new distances, so people bound for a
goal spread over parallel streets and go round a knot instead of into
it. ``congestion`` 0 (or a field given outright, such as
the ring scenario's tangent) keeps the static shortest paths.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from engine.system import Phase, System
from systems.goals import FlowField, Goals
from systems.navigation_settings import NavigationSettings

GAMMA, RHO_MAX = 1.913, 5.4  # Weidmann (1993): /m^2
WINDOW = 2.5  # m, about the side of the square the density is averaged over (:func:`window_half`)
MAX_SLOWDOWN = 20.0  # the largest v0 / v(rho) counted (at and past rho_max v is 0)


def weidmann_speed(rho: np.ndarray, v0: float = 1.34) -> np.ndarray:
    """Weidmann's walking speed (m/s) at density ``rho`` (/m^2); v0 at rho 0, 0 at rho_max and above."""
    rho = np.asarray(rho, np.float64)
    with np.errstate(divide="ignore"):
        inv = np.where(rho > 0.0, 1.0 / np.maximum(rho, 1e-300), np.inf)
    return v0 * np.clip(1.0 - np.exp(-GAMMA * (inv - 1.0 / RHO_MAX)), 0.0, 1.0)


@nb.njit(cache=True)
def crowd_counts(position, x0, z0, inv, out):
    """Agents per cell of the grid ``out`` (nz, nx) float32 (zeroed first) of 1 / ``inv`` m from (x0, z0);
    positions off the grid or not finite are not counted."""
    out[:, :] = 0.0
    nz, nx = out.shape
    for r in range(position.shape[0]):
        fi = (np.float64(position[r, 2]) - z0) * inv
        fj = (np.float64(position[r, 0]) - x0) * inv
        if fi >= 0.0 and fj >= 0.0 and fi < nz and fj < nx:  # False for NaN; floats first: int() of 1e19 overflows
            out[int(fi), int(fj)] += 1.0


def box_sum(values: np.ndarray, half: int) -> np.ndarray:
    """Sum of ``values`` (nz, nx) over the (2 half + 1)^2 cells around each cell (clipped at the edges)."""
    out = np.asarray(values, np.float64)
    for axis in (0, 1):
        c = np.cumsum(out, axis=axis)
        c = np.concatenate([np.zeros_like(np.take(c, [0], axis=axis)), c], axis=axis)
        n = out.shape[axis]
        hi = np.minimum(np.arange(n) + half + 1, n)
        lo = np.maximum(np.arange(n) - half, 0)
        out = np.take(c, hi, axis=axis) - np.take(c, lo, axis=axis)
    return out


def window_half(cell: float) -> int:
    """h: the density window is the (2 h + 1)^2 cells around a cell, the odd count nearest ``WINDOW`` m a side."""
    return max(0, round(0.5 * (WINDOW / cell - 1.0)))


def crowd_density(position: np.ndarray, field: FlowField) -> np.ndarray:
    """Agents per walkable m^2 (nz, nx) around each cell of ``field``'s grid (:func:`window_half`)."""
    counts = np.empty(field.walkable.shape, np.float32)
    crowd_counts(position, field.x0, field.z0, 1.0 / field.cell, counts)
    half = window_half(field.cell)
    area = box_sum(field.walkable, half) * field.cell ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(area > 0.0, box_sum(counts, half) / np.maximum(area, 1e-300), 0.0)


def congestion_factor(position: np.ndarray, field: FlowField, congestion: float) -> np.ndarray:
    """The factor (nz, nx) float32 >= 1 on each cell's cost: ``1 + congestion (v0 / v(rho) - 1)``, capped."""
    speed = weidmann_speed(crowd_density(position, field), 1.0)
    slowdown = np.minimum(1.0 / np.maximum(speed, 1.0 / MAX_SLOWDOWN), MAX_SLOWDOWN)
    return (1.0 + congestion * (slowdown - 1.0)).astype(np.float32)


class RerouteSchedule:
    """Which goals to recompute this step: round robin, all ``count`` once per ``period`` s, ``batch`` at a time
    (the fields of a batch are computed in parallel, one per thread)."""

    def __init__(self, count: int, period: float, batch: int = 1) -> None:
        self.count, self.period, self.batch = count, period, max(1, min(batch, count))
        self._credit, self._next = 0.0, 0

    def due(self, dt: float) -> np.ndarray:
        self._credit = min(self._credit + max(dt, 0.0) * self.count / self.period, float(self.count))
        m = int(math.floor(self._credit + 1e-9))  # 120 steps of 1/30 s make a whole 4 s
        m -= m % self.batch if m < self.count else 0
        self._credit = max(self._credit - m, 0.0)
        goals = (self._next + np.arange(m)) % self.count
        self._next = (self._next + m) % self.count
        return goals


class Congestion(System):
    """Recompute goals' flow fields in turn with the crowd's congestion in their costs (module docstring)."""

    phase = Phase.SIMULATE
    before = (Goals,)
    reads = ("position",)
    needs = (NavigationSettings,)
    needs_mut = (FlowField,)

    def setup(self, world) -> None:
        self._schedule: RerouteSchedule | None = None

    def run_if(self) -> bool:
        field = self.world.resource(FlowField)
        return self.world.resource(NavigationSettings).congestion > 0 and field.recomputable

    def run(self, dt: float) -> None:
        field, settings = self.world.resource(FlowField), self.world.resource(NavigationSettings)
        if self._schedule is None or self._schedule.count != field.count:
            self._schedule = RerouteSchedule(field.count, settings.reroute, settings.reroute_batch)
        goals = self._schedule.due(settings.clamp_dt(dt))
        if goals.size:
            field.recompute(goals, congestion_factor(self.world.agents["position"], field, settings.congestion))
