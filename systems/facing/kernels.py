"""Numba kernel of facing: turn each body towards the way it walks.

Written to vectorise (one of the crowd's per-step passes, so it must cost
next to nothing at a million agents): no library calls in the loop, only
selects (the walked direction computed for every row, then chosen), and
the result into an array of its own (written in place, the loop would
not vectorise). LLVM vectorises a loop only over arrays whose steps it
knows: the loop is its own compiled function (:func:`_turn`) over one
block's contiguous slices, the velocity's two columns first copied out
of their (n, 2) rows. Read in numba's parallel loop body, or through the
(n, 2) array's strides, it stayed scalar (the pass now takes 0.326x its
time then at 1M: ``docs/report/navigation_commits_facing_memo_1m.txt``).
The direction is a polynomial arctangent
(Cephes' ``atanf`` on a reduced argument, evaluated in float64), within
1e-8 rad of ``math.atan2``: far below the float32 heading's own rounding
near 2 pi (4.8e-7 rad) and a view's width of any impostor atlas.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from engine.errors import InvalidValueError

TWO_PI = 2.0 * math.pi
TAN_PI_8 = math.tan(math.pi / 8.0)
BLOCK = 1024  # rows per parallel task, each block one call of :func:`_turn`


@nb.njit(cache=True, inline="always")
def direction(x, z):
    """The angle of (x, z) from +Z towards +X, rad in [-pi, pi] (``math.atan2(x, z)`` within 1e-8; (0, 0): NaN)."""
    ax, az = abs(x), abs(z)
    a = min(ax, az) / max(ax, az)  # in [0, 1]
    big = a > TAN_PI_8
    t = (a - 1.0) / (a + 1.0) if big else a  # |t| <= tan(pi / 8): atan(a) = pi / 4 + atan(t) when big
    s = t * t
    q = (((8.05374449538e-2 * s - 1.38776856032e-1) * s + 1.99777106478e-1) * s - 3.33329491539e-1) * s * t + t
    q = q + 0.25 * math.pi if big else q
    q = 0.5 * math.pi - q if ax > az else q
    q = math.pi - q if z < 0.0 else q
    return -q if x < 0.0 else q


@nb.njit(cache=True, parallel=True, error_model="numpy")
def face(heading, bearing, velocity, speed, slow, drift, max_turn, out):
    """Each body's ``heading`` (n,) float32 (rad) turned towards the way it walks by at most ``max_turn`` rad,
    into ``out`` (n,) float32 (not ``heading`` itself): towards the direction of its ``velocity`` (n, 2) float32
    (m/s, x z, smoothed by locomotion) when that is faster than max(``slow`` times its preferred ``speed`` (n,)
    float32, ``drift`` m/s), else towards its ``bearing`` (n,) float32 (where it wants to go: a held-up or
    standing agent faces its way, not its jostle).

    Angles are from +Z towards +X (``heading`` 0 faces +Z), of any value;
    the turn goes the short way round (across 0 and 2 pi alike) and
    ``out`` is in [0, 2 pi). A non-finite velocity counts as standing; a
    non-finite target (the bearing) keeps the heading, a non-finite
    heading takes its target at once, and both non-finite give 0.
    ``max_turn`` 0 (a step of dt 0) only wraps the heading. Arrays of
    other lengths than ``heading``'s (or a velocity not (n, 2)) are refused
    (:class:`InvalidValueError`) before a row is read.
    """
    n = heading.shape[0]
    if (bearing.shape[0] != n or velocity.shape[0] != n or velocity.shape[1] != 2 or speed.shape[0] != n
            or out.shape[0] != n):
        raise InvalidValueError("face: heading, bearing, velocity (n, 2), speed and out must have one length n")
    for block in nb.prange((n + BLOCK - 1) // BLOCK):
        lo, hi = block * BLOCK, min(n, (block + 1) * BLOCK)
        vx, vz = np.empty(hi - lo, np.float32), np.empty(hi - lo, np.float32)
        for r in range(lo, hi):
            vx[r - lo], vz[r - lo] = velocity[r, 0], velocity[r, 1]
        _turn(heading[lo:hi], bearing[lo:hi], vx, vz, speed[lo:hi], slow, drift, max_turn, out[lo:hi])


@nb.njit(cache=True, error_model="numpy")
def _turn(heading, bearing, vx, vz, speed, slow, drift, max_turn, out):
    """:func:`face` on one block's rows, the velocity's columns ``vx``, ``vz`` apart (all contiguous, so the loop
    runs in vector lanes)."""
    for r in range(heading.shape[0]):
        x, z = np.float64(vx[r]), np.float64(vz[r])
        v2 = x * x + z * z
        floor = max(slow * np.float64(speed[r]), drift)
        walking = (v2 > floor * floor) & (v2 < math.inf)  # NaN: standing
        walked = direction(x, z)  # for every row (a select, not a branch: a branch keeps the loop scalar)
        target = walked if walking else np.float64(bearing[r])
        h = np.float64(heading[r])
        target = target if target - target == 0.0 else h  # x - x is 0 exactly when x is finite
        h = h if h - h == 0.0 else target
        h = h if h - h == 0.0 else 0.0
        target = target if target - target == 0.0 else 0.0
        d = target - h
        d -= TWO_PI * math.floor((d + math.pi) / TWO_PI)  # into [-pi, pi): the short way
        a = h + min(max(d, -max_turn), max_turn)
        a -= TWO_PI * math.floor(a / TWO_PI)
        f = np.float32(a)
        out[r] = f if f < np.float32(TWO_PI) else np.float32(0.0)  # just under 2 pi rounds to 2 pi in float32
