"""Point lights (a resource): with :class:`~engine.render.lighting.Sunlight`, the scene's light set.

Each light has a position (m), an RGB colour, ambient and diffuse
intensities and the OpenGL attenuation ``att(d) = 1 / (Kc + Kl d + Kq d^2)``
with ``Kc > 0``, ``Kl, Kq >= 0``, so it is finite at ``d = 0`` (a light at an
agent's centre or at its feet is defined). A light's **range** is the
distance where ``att`` falls to 1/256 (its contribution is then below
1/256 of what it gives at ``Kc = 1`` and d = 0, under one 8-bit step);
lights with ``Kl = Kq = 0`` never fade and reach everywhere (range inf).
Everything coming in is validated (finite positions and colours,
intensities >= 0, the attenuation rule) before anything is stored, so a
refused call leaves the set as it was. Lights move with :meth:`move`;
the gather and the light tiles read the arrays every frame.
"""

from __future__ import annotations

import math

import numpy as np

from engine.errors import InvalidValueError

CUTOFF = 1.0 / 256.0  # attenuation at a light's range
FIELDS = ("position", "colour", "ambient", "diffuse", "kc", "kl", "kq")


def light_range(kc: np.ndarray, kl: np.ndarray, kq: np.ndarray) -> np.ndarray:
    """Distance (m) where ``1 / (kc + kl d + kq d^2)`` reaches CUTOFF.

    0 when kc alone is below it, inf when it never fades (kl = kq = 0).
    """
    kc, kl, kq = (np.asarray(v, np.float64) for v in (kc, kl, kq))
    need = np.maximum(1.0 / CUTOFF - kc, 0.0)  # kl d + kq d^2 = need
    with np.errstate(divide="ignore", invalid="ignore"):
        quadratic = 2.0 * need / (kl + np.sqrt(kl * kl + 4.0 * kq * need))  # stable root, also for kq = 0
    return np.where(need == 0.0, 0.0, np.where((kl == 0.0) & (kq == 0.0), np.inf, quadratic))


def attenuation_for_range(distance: float, kc: float = 1.0, kl: float = 0.0) -> float:
    """The ``Kq`` that gives a light of constants ``kc``, ``kl`` the range ``distance`` m."""
    if not (math.isfinite(distance) and distance > 0):
        raise InvalidValueError(f"a light range must be finite and > 0 m, got {distance}")
    return max((1.0 / CUTOFF - kc - kl * distance) / (distance * distance), 0.0)


class PointLights:
    """Up to any number of point lights as arrays (see the module docstring)."""

    def __init__(self) -> None:
        self.position = np.zeros((0, 3), np.float64)
        self.colour = np.zeros((0, 3), np.float32)
        self.ambient = np.zeros(0, np.float32)
        self.diffuse = np.zeros(0, np.float32)
        self.kc = np.ones(0, np.float32)
        self.kl = np.zeros(0, np.float32)
        self.kq = np.zeros(0, np.float32)
        self.range = np.zeros(0, np.float64)
        self.version = 0  # bumped by every change: GPU copies rebuild when it moves

    @property
    def count(self) -> int:
        return len(self.position)

    def add(self, position, colour=(1.0, 1.0, 1.0), ambient=0.0, diffuse=1.0, kc=1.0, kl=0.0, kq=1.0) -> np.ndarray:
        """Add lights (every argument broadcast to the lights of ``position`` (n, 3)); return their indices."""
        position = np.asarray(position, np.float64)
        if position.ndim == 1:
            position = position[None]
        if position.ndim != 2 or position.shape[1] != 3:
            raise InvalidValueError(f"light positions must be (n, 3), got {position.shape}")
        n = len(position)
        try:
            colour = np.broadcast_to(np.asarray(colour, np.float64), (n, 3))
            scalars = [np.broadcast_to(np.asarray(v, np.float64), (n,)) for v in (ambient, diffuse, kc, kl, kq)]
        except ValueError as exc:
            raise InvalidValueError(f"light parameters do not fit {n} lights: {exc}") from None
        ambient, diffuse, kc, kl, kq = scalars
        _check_finite("position", position)
        for name, values in (("colour", colour), ("ambient", ambient), ("diffuse", diffuse), ("Kc", kc),
                             ("Kl", kl), ("Kq", kq)):
            _check_finite(name, values)
            floor_ok = values > 0 if name == "Kc" else values >= 0
            if not floor_ok.all():
                row = int(np.flatnonzero(~floor_ok.reshape(n, -1).all(axis=1))[0])
                rule = "> 0 (finite attenuation at distance 0)" if name == "Kc" else ">= 0"
                raise InvalidValueError(f"light {name} must be {rule}; light {row} has {values[row]}")
        first = self.count
        self.position = np.concatenate([self.position, position])
        self.colour = np.concatenate([self.colour, colour.astype(np.float32)])
        self.ambient = np.concatenate([self.ambient, ambient.astype(np.float32)])
        self.diffuse = np.concatenate([self.diffuse, diffuse.astype(np.float32)])
        self.kc = np.concatenate([self.kc, kc.astype(np.float32)])
        self.kl = np.concatenate([self.kl, kl.astype(np.float32)])
        self.kq = np.concatenate([self.kq, kq.astype(np.float32)])
        self.range = light_range(self.kc, self.kl, self.kq)
        self.version += 1
        return np.arange(first, self.count)

    def move(self, indices, position) -> None:
        """Move lights ``indices`` to ``position`` (n, 3) (validated first: a refused move moves nothing)."""
        indices = self._indices(indices)
        position = np.broadcast_to(np.asarray(position, np.float64), (len(indices), 3))
        _check_finite("position", position)
        self.position[indices] = position
        self.version += 1

    def remove(self, indices) -> None:
        keep = np.ones(self.count, bool)
        keep[self._indices(indices)] = False
        for name in (*FIELDS, "range"):
            setattr(self, name, getattr(self, name)[keep])
        self.version += 1

    def clear(self) -> None:
        self.remove(np.arange(self.count))

    def _indices(self, indices) -> np.ndarray:
        indices = np.atleast_1d(np.asarray(indices))
        if indices.size and (indices.dtype.kind not in "iu" or indices.min() < 0 or indices.max() >= self.count):
            raise InvalidValueError(f"light indices must be integers in 0..{self.count - 1}, got {indices}")
        return indices.astype(np.int64)

    def packed(self, eye: np.ndarray | None = None) -> np.ndarray:
        """(n, 16) float32 rows: position (minus ``eye``, in float64 first), range, ambient RGB, Kc,
        diffuse RGB, Kl, Kq and 3 unused: the layout of the gather kernel and of the GPU light texture."""
        out = np.zeros((self.count, 16), np.float32)
        out[:, 0:3] = self.position - (0.0 if eye is None else np.asarray(eye, np.float64))
        out[:, 3] = np.minimum(self.range, np.finfo(np.float32).max)
        out[:, 4:7] = self.colour * self.ambient[:, None]
        out[:, 7] = self.kc
        out[:, 8:11] = self.colour * self.diffuse[:, None]
        out[:, 11] = self.kl
        out[:, 12] = self.kq
        return out


def _check_finite(name: str, values: np.ndarray) -> None:
    bad = ~np.isfinite(values)
    if bad.any():
        row = int(np.flatnonzero(bad.reshape(len(values), -1).any(axis=1))[0])
        raise InvalidValueError(f"light {name} must be finite; light {row} has {values[row]}")
