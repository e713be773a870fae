"""View layouts: which view directions an impostor is sampled from.

A *view direction* is the unit vector from the character towards the eye,
in the character's frame (Y up, the character facing +Z). Only the upper
hemisphere is sampled; a direction below the horizon is clamped to the
horizon (its Y set to 0), and one with no horizontal part below the horizon
(straight up from beneath) becomes the front view (0, 0, 1).

Two layouts, both with ``encode`` (directions -> sample index), ``decode``
(sample index -> direction) and a stated worst-case angular error:

- :class:`LatLongLayout`, the thesis' rings: ``azimuths`` equal steps of
  azimuth ``atan2(x, z)`` (0 = in front of the character) on each of
  ``elevations`` rings at ``j * 90 / (elevations - 1)`` degrees, the last ring
  straight above. Index = ring * azimuths + azimuth.
- :class:`OctahedralLayout`, a hemi-octahedral n x n grid: the direction's
  L1 projection onto the ground diamond, rotated 45 degrees into the square
  [-1, 1]^2. Index = row * n + column.

What selection and drawing need from a layout comes from its methods, so a
new layout touches only its own class: ``encode_far`` (the selection's
per-agent encode, a kernel where the layout has one), ``blend_glsl`` and
``shader_uniforms`` (the samples blended mode mixes, and their weights),
``ring_of`` (packing order).

Straight down (the eye above the character): the azimuth is undefined, so
every direction within ``POLE_EPS`` of the vertical takes azimuth 0; float
noise around the pole therefore never flips the sample. A zero or
non-finite direction (the eye at the agent) gives the front view (0, 0, 1).

The kernels are numba functions on scalars, so other kernels (impostor
selection) call them directly; the layout objects vectorise them.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from engine.errors import InvalidValueError

TWO_PI = 2.0 * math.pi
HALF_PI = 0.5 * math.pi
POLE_EPS = 1e-6  # horizontal length below which a direction counts as vertical


@nb.njit(cache=True, inline="always")
def _clamped_unit(x: float, y: float, z: float) -> tuple[float, float, float]:
    """Direction clamped to the upper hemisphere and normalised.

    Degenerate input (zero length after clamping, or not finite: the eye at
    the agent, or straight below it) gives the front view (0, 0, 1).
    """
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        return 0.0, 0.0, 1.0
    if y < 0.0:
        y = 0.0
    norm = math.sqrt(x * x + y * y + z * z)
    if norm == 0.0:
        return 0.0, 0.0, 1.0
    return x / norm, y / norm, z / norm


@nb.njit(cache=True)
def latlong_encode_one(x: float, y: float, z: float, azimuths: int, elevations: int, azimuth_step: int) -> int:
    """Sample index of one direction in a lat-long layout.

    ``azimuth_step`` > 1 restricts the choice to every ``azimuth_step``-th
    azimuth (the distance LOD of the texture groups).
    """
    x, y, z = _clamped_unit(x, y, z)
    horizontal = math.sqrt(x * x + z * z)
    elevation = math.atan2(y, horizontal)
    ring = int(math.floor(elevation / (HALF_PI / (elevations - 1)) + 0.5)) if elevations > 1 else 0
    ring = min(max(ring, 0), elevations - 1)
    if horizontal < POLE_EPS:
        return ring * azimuths
    phi = math.atan2(x, z)
    if phi < 0.0:
        phi += TWO_PI
    coarse = azimuths // azimuth_step
    a = int(math.floor(phi / (TWO_PI / coarse) + 0.5)) % coarse
    return ring * azimuths + a * azimuth_step


@nb.njit(cache=True)
def octahedral_encode_one(x: float, y: float, z: float, n: int) -> int:
    """Sample index of one direction in an n x n hemi-octahedral layout."""
    x, y, z = _clamped_unit(x, y, z)
    if math.sqrt(x * x + z * z) < POLE_EPS:  # the pole may sit on a cell corner: pick one, stably
        x, y, z = 0.0, 1.0, 0.0
    l1 = abs(x) + abs(y) + abs(z)
    px, pz = x / l1, z / l1
    u, w = px + pz, px - pz  # rotate the diamond |px| + |pz| <= 1 into the square [-1, 1]^2
    col = min(max(int(math.floor((u + 1.0) * 0.5 * n)), 0), n - 1)
    row = min(max(int(math.floor((w + 1.0) * 0.5 * n)), 0), n - 1)
    return row * n + col


@nb.njit(cache=True)
def _encode_latlong(directions, azimuths, elevations, azimuth_step, out):
    for i in range(directions.shape[0]):
        out[i] = latlong_encode_one(directions[i, 0], directions[i, 1], directions[i, 2], azimuths, elevations, azimuth_step)


@nb.njit(cache=True)
def _encode_octahedral(directions, n, out):
    for i in range(directions.shape[0]):
        out[i] = octahedral_encode_one(directions[i, 0], directions[i, 1], directions[i, 2], n)


@nb.njit(cache=True, parallel=True)
def _encode_latlong_far(local, far, selected, azimuths, elevations, out):
    for i in nb.prange(local.shape[0]):
        if selected[i]:
            out[i] = latlong_encode_one(local[i, 0], local[i, 1], local[i, 2], azimuths, elevations, 2 ** far[i])


@nb.njit(cache=True, parallel=True)
def _encode_octahedral_far(local, selected, n, out):
    for i in nb.prange(local.shape[0]):
        if selected[i]:
            out[i] = octahedral_encode_one(local[i, 0], local[i, 1], local[i, 2], n)


NEAREST_ONLY_GLSL = """
#define LAYOUT_BLENDS 0
void layout_blend(vec3 local, out ivec4 views, out vec4 weights) { views = ivec4(0); weights = vec4(1.0, 0.0, 0.0, 0.0); }
"""

LATLONG_BLEND_GLSL = """
#define LAYOUT_BLENDS 1
uniform ivec2 layout_rings;  // azimuths, elevations
void layout_blend(vec3 local, out ivec4 views, out vec4 weights) {
    // bilinear in (azimuth, elevation) over the 4 samples around the direction; azimuth wraps
    float phi = atan(local.x, local.z);
    if (phi < 0.0) phi += 6.283185307;
    float theta = atan(max(local.y, 0.0), length(local.xz));
    float fa = phi / (6.283185307 / float(layout_rings.x));
    float fr = clamp(theta / (1.570796327 / float(layout_rings.y - 1)), 0.0, float(layout_rings.y - 1));
    int a0 = int(floor(fa)) % layout_rings.x;
    int a1 = (a0 + 1) % layout_rings.x;
    int r0 = min(int(floor(fr)), layout_rings.y - 1);
    int r1 = min(r0 + 1, layout_rings.y - 1);
    float wa = fract(fa), wr = fr - float(r0);
    views = ivec4(r0 * layout_rings.x + a0, r0 * layout_rings.x + a1, r1 * layout_rings.x + a0, r1 * layout_rings.x + a1);
    weights = vec4((1.0 - wa) * (1.0 - wr), wa * (1.0 - wr), (1.0 - wa) * wr, wa * wr);
}
"""

OCTAHEDRAL_BLEND_GLSL = """
#define LAYOUT_BLENDS 1
uniform int layout_n;
void layout_blend(vec3 local, out ivec4 views, out vec4 weights) {
    // bilinear over the grid of cell centres in the rotated square; clamped at the square's edge
    vec3 d = normalize(vec3(local.x, max(local.y, 0.0), local.z) + vec3(0.0, 1e-9, 0.0));
    float l1 = abs(d.x) + abs(d.y) + abs(d.z);
    vec2 p = d.xz / l1;
    vec2 uw = vec2(p.x + p.y, p.x - p.y);
    vec2 f = clamp((uw + 1.0) * 0.5 * float(layout_n) - 0.5, 0.0, float(layout_n - 1));
    ivec2 c0 = ivec2(floor(f));
    ivec2 c1 = min(c0 + 1, ivec2(layout_n - 1));
    vec2 w = f - vec2(c0);
    views = ivec4(c0.y * layout_n + c0.x, c0.y * layout_n + c1.x, c1.y * layout_n + c0.x, c1.y * layout_n + c1.x);
    weights = vec4((1.0 - w.x) * (1.0 - w.y), w.x * (1.0 - w.y), (1.0 - w.x) * w.y, w.x * w.y);
}
"""


def _as_directions(directions: object) -> np.ndarray:
    d = np.asarray(directions, dtype=np.float64)
    if d.ndim == 1:
        d = d[None]
    if d.ndim != 2 or d.shape[1] != 3:
        raise InvalidValueError(f"directions must have shape (n, 3), got {d.shape}")
    return np.ascontiguousarray(d)


def clamp_to_hemisphere(directions: np.ndarray) -> np.ndarray:
    """Numpy reference of the kernels' clamping: (n, 3) -> (n, 3) unit vectors, y >= 0."""
    d = _as_directions(directions).copy()
    bad = ~np.isfinite(d).all(axis=1)
    d[bad] = (0.0, 0.0, 1.0)
    d[:, 1] = np.maximum(d[:, 1], 0.0)
    norm = np.linalg.norm(d, axis=1)
    zero = norm == 0.0
    d[zero] = (0.0, 0.0, 1.0)
    norm[zero] = 1.0
    return d / norm[:, None]


def angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angles (n,) in radians between unit vectors a and b (n, 3), robust near 0 and pi."""
    cross = np.linalg.norm(np.cross(a, b), axis=-1)
    dot = np.einsum("ij,ij->i", a, b)
    return np.arctan2(cross, dot)


_KINDS: dict[str, type] = {}


class ViewLayout(abc.ABC):
    """Common interface: ``count`` samples, ``encode``, ``decode``, ``max_error``.

    A subclass with a ``kind`` string is registered under it, so
    :func:`layout_from_params` rebuilds it from a database header.
    """

    kind: str
    count: int
    lod_levels: int

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        kind = cls.__dict__.get("kind")
        if isinstance(kind, str):
            _KINDS[kind] = cls

    @classmethod
    def from_params(cls, params: dict) -> ViewLayout:
        """The layout described by :meth:`params` (integer parameters by name)."""
        return cls(**{k: int(v) for k, v in params.items() if k != "kind"})

    @abc.abstractmethod
    def encode(self, directions: object, lod: int | None = None) -> np.ndarray:
        """Sample indices (n,) int32 of view directions (n, 3) in the character frame."""

    @abc.abstractmethod
    def decode(self, indices: object) -> np.ndarray:
        """Unit view directions (n, 3) float64 of sample indices (n,)."""

    @abc.abstractmethod
    def boundary(self, per_edge: int) -> np.ndarray:
        """Directions (count, 4 * per_edge, 3) along the edge of each sample's cell."""

    @abc.abstractmethod
    def params(self) -> dict:
        """JSON-able description, enough to rebuild the layout with :func:`layout_from_params`."""

    @abc.abstractmethod
    def groups(self) -> np.ndarray:
        """Texture group (count,) int32 of every sample (0 = used by the farthest agents)."""

    @abc.abstractmethod
    def mirror(self, indices: object) -> np.ndarray:
        """Sample indices (n,) of the directions mirrored in x ((x, y, z) -> (-x, y, z))."""

    def lod_of_far(self, far: int) -> int:
        """Texture-group level used by an agent beyond ``far`` LOD thresholds (0 = farthest level)."""
        return max(self.lod_levels - 1 - int(far), 0)

    def encode_far(self, local: np.ndarray, far: np.ndarray, selected: np.ndarray, out: np.ndarray) -> None:
        """Per agent, ``out[i]`` = sample of direction ``local[i]`` at LOD ``far[i]``, where ``selected[i]``.

        local : (n, 3) float32 directions towards the eye in the agent frame;
        far : (n,) int8 LOD thresholds passed; selected : (n,) bool; out : (n,) int32.
        This default goes through :meth:`encode` level by level (numpy
        speed) and checks what it returns, since those indices go on to a
        kernel; layouts override it with a kernel of their own.
        """
        for level in np.unique(far[selected]):
            rows = np.flatnonzero(selected & (far == level))
            views = np.asarray(self.encode(local[rows], lod=self.lod_of_far(level)))
            if views.shape != rows.shape or (views.size and (views.min() < 0 or views.max() >= self.count)):
                raise InvalidValueError(f"{type(self).__name__}.encode returned sample indices outside "
                                        f"0..{self.count - 1} (or the wrong number of them)")
            out[rows] = views

    def ring_of(self, indices: object) -> np.ndarray:
        """Elevation group (n,) of samples, for packing order (one group unless a layout has rings)."""
        return np.zeros(np.asarray(indices).reshape(-1).shape, np.int64)

    def elevation_ring_step(self) -> float:
        """Radians between elevation rings, for the thesis' texture groups by elevation (0: the layout has none)."""
        return 0.0

    def blend_glsl(self) -> str:
        """GLSL defining ``layout_blend(local, out views, out weights)``: the samples to blend and their weights.

        The default blends nothing (``LAYOUT_BLENDS`` 0: blended mode shows the nearest sample).
        """
        return NEAREST_ONLY_GLSL

    def shader_uniforms(self) -> dict[str, object]:
        """Values of the uniforms :meth:`blend_glsl` declares."""
        return {}

    def camera_up(self, indices: object) -> np.ndarray:
        """Bake-camera up vectors (n, 3): the direction of increasing elevation.

        Defined at the pole too (as the limit along the sample's azimuth),
        so every sample has a well-defined image roll.
        """
        d = self.decode(indices)
        horizontal = np.hypot(d[:, 0], d[:, 2])
        phi = self.azimuth_of(indices)
        up = np.empty_like(d)
        up[:, 0] = -d[:, 1] * np.sin(phi)
        up[:, 1] = horizontal
        up[:, 2] = -d[:, 1] * np.cos(phi)
        return up / np.linalg.norm(up, axis=1, keepdims=True)

    def azimuth_of(self, indices: object) -> np.ndarray:
        """Azimuth (n,) of each sample's direction; the layout's own value at the pole."""
        d = self.decode(indices)
        return np.mod(np.arctan2(d[:, 0], d[:, 2]), TWO_PI)

    def max_error(self, per_edge: int = 256) -> float:
        """Stated worst-case angle (radians) between a hemisphere direction and its sample.

        The farthest point of a cell from its sample lies on the cell's edge;
        the edge is walked at ``per_edge`` points a side and the largest gap
        between neighbouring edge points is added as a margin, so the value
        bounds the true maximum.
        """
        edge = self.boundary(per_edge)
        centres = self.decode(np.arange(self.count))
        flat = edge.reshape(-1, 3)
        angles = angle_between(flat, np.repeat(centres, edge.shape[1], axis=0)).reshape(edge.shape[:2])
        gaps = angle_between(edge.reshape(-1, 3), np.roll(edge, -1, axis=1).reshape(-1, 3))
        return float(angles.max() + 0.5 * gaps.max())


@dataclass(frozen=True)
class LatLongLayout(ViewLayout):
    """Latitude-longitude rings: ``azimuths`` x ``elevations`` samples (thesis: 32 x 8)."""

    azimuths: int = 32
    elevations: int = 8
    kind = "latlong"

    def __post_init__(self) -> None:
        for name in ("azimuths", "elevations"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise InvalidValueError(f"LatLongLayout {name} must be a positive integer, got {value!r}")
        if self.elevations < 2:
            raise InvalidValueError("LatLongLayout needs at least 2 elevation rings (the horizon and the pole)")

    @property
    def count(self) -> int:
        return self.azimuths * self.elevations

    @property
    def ring_step(self) -> float:
        """Elevation between rings, radians."""
        return HALF_PI / (self.elevations - 1)

    @property
    def lod_levels(self) -> int:
        """Number of azimuth texture groups (4 for 32 azimuths: 4, 8, 16, 32 directions)."""
        levels, a = 1, self.azimuths
        while a % 2 == 0 and a // 2 >= 4 and levels < 4:
            a //= 2
            levels += 1
        return levels

    def azimuth_step(self, lod: int) -> int:
        """Stride between usable azimuths at texture-group level ``lod`` (0 = farthest)."""
        levels = self.lod_levels
        if not 0 <= lod < levels:
            raise InvalidValueError(f"lod must be in 0..{levels - 1}, got {lod}")
        return 2 ** (levels - 1 - lod)

    def group_of_azimuth(self, azimuth_index: np.ndarray) -> np.ndarray:
        """Texture group (0 = used by the farthest agents) of azimuth indices."""
        a = np.asarray(azimuth_index)
        group = np.full(a.shape, self.lod_levels - 1, dtype=np.int32)
        for level in range(self.lod_levels - 2, -1, -1):
            group[a % self.azimuth_step(level) == 0] = level
        return group

    def groups(self) -> np.ndarray:
        """Texture group (count,) int32 of every sample."""
        return self.group_of_azimuth(np.arange(self.count) % self.azimuths)

    def encode(self, directions: object, lod: int | None = None) -> np.ndarray:
        d = _as_directions(directions)
        step = 1 if lod is None else self.azimuth_step(lod)
        out = np.empty(d.shape[0], dtype=np.int32)
        _encode_latlong(d, self.azimuths, self.elevations, step, out)
        return out

    def decode(self, indices: object) -> np.ndarray:
        idx = self._check(indices)
        ring, a = np.divmod(idx, self.azimuths)
        theta = ring * self.ring_step
        phi = a * (TWO_PI / self.azimuths)
        return np.stack([np.cos(theta) * np.sin(phi), np.sin(theta), np.cos(theta) * np.cos(phi)], axis=1)

    def azimuth_of(self, indices: object) -> np.ndarray:
        return (self._check(indices) % self.azimuths) * (TWO_PI / self.azimuths)

    def boundary(self, per_edge: int) -> np.ndarray:
        idx = np.arange(self.count)
        ring, a = np.divmod(idx, self.azimuths)
        half_t, half_p = 0.5 * self.ring_step, math.pi / self.azimuths
        t0 = np.clip(ring * self.ring_step - half_t, 0.0, HALF_PI)
        t1 = np.clip(ring * self.ring_step + half_t, 0.0, HALF_PI)
        p0 = a * (TWO_PI / self.azimuths) - half_p
        p1 = p0 + 2 * half_p
        s = np.linspace(0.0, 1.0, per_edge, endpoint=False)[None]
        theta = np.concatenate([t0[:, None] + (t1 - t0)[:, None] * s, np.repeat(t1[:, None], per_edge, 1),
                                t1[:, None] - (t1 - t0)[:, None] * s, np.repeat(t0[:, None], per_edge, 1)], axis=1)
        phi = np.concatenate([np.repeat(p0[:, None], per_edge, 1), p0[:, None] + (p1 - p0)[:, None] * s,
                              np.repeat(p1[:, None], per_edge, 1), p1[:, None] - (p1 - p0)[:, None] * s], axis=1)
        return np.stack([np.cos(theta) * np.sin(phi), np.sin(theta), np.cos(theta) * np.cos(phi)], axis=-1)

    def params(self) -> dict:
        return {"kind": self.kind, "azimuths": int(self.azimuths), "elevations": int(self.elevations)}

    def encode_far(self, local: np.ndarray, far: np.ndarray, selected: np.ndarray, out: np.ndarray) -> None:
        _encode_latlong_far(local, far, selected, self.azimuths, self.elevations, out)

    def ring_of(self, indices: object) -> np.ndarray:
        return np.asarray(indices, np.int64).reshape(-1) // self.azimuths

    def elevation_ring_step(self) -> float:
        return self.ring_step

    def blend_glsl(self) -> str:
        return LATLONG_BLEND_GLSL

    def shader_uniforms(self) -> dict[str, object]:
        return {"layout_rings": (int(self.azimuths), int(self.elevations))}

    def mirror(self, indices: object) -> np.ndarray:
        ring, a = np.divmod(self._check(indices), self.azimuths)
        return (ring * self.azimuths + (self.azimuths - a) % self.azimuths).astype(np.int32)

    def _check(self, indices: object) -> np.ndarray:
        idx = np.asarray(indices, dtype=np.int64).reshape(-1)
        if ((idx < 0) | (idx >= self.count)).any():
            raise InvalidValueError(f"sample indices outside 0..{self.count - 1}")
        return idx


@dataclass(frozen=True)
class OctahedralLayout(ViewLayout):
    """Hemi-octahedral ``n`` x ``n`` grid of view directions."""

    n: int = 16
    kind = "octahedral"

    def __post_init__(self) -> None:
        if isinstance(self.n, bool) or not isinstance(self.n, (int, np.integer)) or self.n < 1:
            raise InvalidValueError(f"OctahedralLayout n must be a positive integer, got {self.n!r}")

    @property
    def count(self) -> int:
        return self.n * self.n

    @property
    def lod_levels(self) -> int:
        return 1

    def groups(self) -> np.ndarray:
        return np.zeros(self.count, dtype=np.int32)

    def encode(self, directions: object, lod: int | None = None) -> np.ndarray:
        d = _as_directions(directions)
        out = np.empty(d.shape[0], dtype=np.int32)
        _encode_octahedral(d, self.n, out)
        return out

    def _from_square(self, u: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Directions (..., 3) of square coordinates u, w in [-1, 1]."""
        px, pz = 0.5 * (u + w), 0.5 * (u - w)
        py = 1.0 - np.abs(px) - np.abs(pz)
        d = np.stack([px, np.maximum(py, 0.0), pz], axis=-1)
        return d / np.linalg.norm(d, axis=-1, keepdims=True)

    def decode(self, indices: object) -> np.ndarray:
        idx = np.asarray(indices, dtype=np.int64).reshape(-1)
        if ((idx < 0) | (idx >= self.count)).any():
            raise InvalidValueError(f"sample indices outside 0..{self.count - 1}")
        row, col = np.divmod(idx, self.n)
        return self._from_square((col + 0.5) * 2.0 / self.n - 1.0, (row + 0.5) * 2.0 / self.n - 1.0)

    def boundary(self, per_edge: int) -> np.ndarray:
        row, col = np.divmod(np.arange(self.count), self.n)
        u0, w0 = col * 2.0 / self.n - 1.0, row * 2.0 / self.n - 1.0
        c = 2.0 / self.n
        s = np.linspace(0.0, 1.0, per_edge, endpoint=False)[None] * c
        u = np.concatenate([u0[:, None] + s, np.repeat(u0[:, None] + c, per_edge, 1),
                            u0[:, None] + c - s, np.repeat(u0[:, None], per_edge, 1)], axis=1)
        w = np.concatenate([np.repeat(w0[:, None], per_edge, 1), w0[:, None] + s,
                            np.repeat(w0[:, None] + c, per_edge, 1), w0[:, None] + c - s], axis=1)
        return self._from_square(u, w)

    def params(self) -> dict:
        return {"kind": self.kind, "n": int(self.n)}

    def encode_far(self, local: np.ndarray, far: np.ndarray, selected: np.ndarray, out: np.ndarray) -> None:
        _encode_octahedral_far(local, selected, self.n, out)

    def blend_glsl(self) -> str:
        return OCTAHEDRAL_BLEND_GLSL

    def shader_uniforms(self) -> dict[str, object]:
        return {"layout_n": int(self.n)}

    def mirror(self, indices: object) -> np.ndarray:
        idx = np.asarray(indices, dtype=np.int64).reshape(-1)
        if ((idx < 0) | (idx >= self.count)).any():
            raise InvalidValueError(f"sample indices outside 0..{self.count - 1}")
        row, col = np.divmod(idx, self.n)  # x -> -x maps (u, w) to (-w, -u)
        return ((self.n - 1 - col) * self.n + (self.n - 1 - row)).astype(np.int32)


def layout_from_params(params: dict) -> ViewLayout:
    """Rebuild a layout from :meth:`ViewLayout.params`."""
    kind = params.get("kind")
    cls = _KINDS.get(kind) if isinstance(kind, str) else None
    if cls is None:
        raise InvalidValueError(f"unknown view layout kind {kind!r}; known: {sorted(_KINDS)}")
    try:
        return cls.from_params(params)
    except (TypeError, ValueError, KeyError) as exc:
        raise InvalidValueError(f"bad {kind} layout parameters {params}: {exc}") from None
