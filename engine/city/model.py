"""A city: extruded footprints (buildings, walls, platforms) on flat ground, or a mesh.

Coordinates are local to the city (right-handed, Y up, metres); ``origin``
(float64) is where the local origin lies in the source's coordinates, so a
city 100 km from its source's origin is simulated near zero and with the
same float32 precision as one at the origin.

Loaders: a mesh (OBJ, GLB, ... through trimesh); GeoJSON polygons with a
``height`` property (metres; an optional ``base`` too); an ``.npz`` with
``rings`` (m, 2) xz vertices, ``offsets`` (k + 1,) start of each ring, and
``heights`` (k,). GeoJSON x/y map to our x/-z (north is -Z).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from engine.errors import InvalidValueError


@dataclass
class City:
    """Footprint polygons with heights, and/or a mesh, inside ``bounds``.

    Parameters
    ----------
    footprints : list of (k, 2) float64
        Polygon rings in local (x, z), k >= 3, any winding.
    heights : (n,) float64
        Top of each extruded footprint above the ground, m (> 0).
    bounds : (4,) float64
        x_min, z_min, x_max, z_max of the walkable area, m.
    origin : (3,) float64
        Position of the local origin in source coordinates.
    mesh : trimesh.Trimesh, optional
        Geometry for cities loaded as meshes (footprints may then be empty).
    """

    footprints: list[np.ndarray]
    heights: np.ndarray
    bounds: np.ndarray
    origin: np.ndarray = field(default_factory=lambda: np.zeros(3))
    mesh_data: trimesh.Trimesh | None = None
    name: str = "city"

    def __post_init__(self) -> None:
        self.heights = np.asarray(self.heights, np.float64).reshape(-1)
        self.bounds = np.asarray(self.bounds, np.float64).reshape(4)
        self.origin = np.asarray(self.origin, np.float64).reshape(3)
        self.footprints = [np.asarray(f, np.float64).reshape(-1, 2) for f in self.footprints]
        if len(self.footprints) != len(self.heights):
            raise InvalidValueError(f"{self.name}: {len(self.footprints)} footprints but {len(self.heights)} heights")
        for i, (ring, h) in enumerate(zip(self.footprints, self.heights)):
            if len(ring) < 3 or not np.isfinite(ring).all():
                raise InvalidValueError(f"{self.name}: footprint {i} needs >= 3 finite vertices")
            if not (math.isfinite(h) and h > 0):
                raise InvalidValueError(f"{self.name}: footprint {i} has height {h}; heights must be > 0 m")
        x0, z0, x1, z1 = self.bounds
        if not (np.isfinite(self.bounds).all() and x1 > x0 and z1 > z0):
            raise InvalidValueError(f"{self.name}: bounds {self.bounds.tolist()} must be finite with max > min")

    @property
    def size(self) -> tuple[float, float]:
        """Width along x and depth along z, m."""
        return float(self.bounds[2] - self.bounds[0]), float(self.bounds[3] - self.bounds[1])

    def to_local(self, points: np.ndarray) -> np.ndarray:
        """Source coordinates (n, 3) float64 -> local (n, 3) float64."""
        return np.asarray(points, np.float64) - self.origin

    def mesh(self) -> trimesh.Trimesh:
        """Ground quad plus extruded footprints (or the loaded mesh), in local coordinates."""
        if self.mesh_data is not None:
            return self.mesh_data
        x0, z0, x1, z1 = self.bounds
        ground = trimesh.Trimesh([[x0, 0, z0], [x1, 0, z0], [x1, 0, z1], [x0, 0, z1]], [[0, 2, 1], [0, 3, 2]],
                                 process=False)
        parts = [ground] + [extrude(ring, h) for ring, h in zip(self.footprints, self.heights)]
        self.mesh_data = trimesh.util.concatenate(parts)
        return self.mesh_data


def extrude(ring: np.ndarray, height: float) -> trimesh.Trimesh:
    """Closed prism (walls and roof; the floor is left out) over an xz ring."""
    ring = np.asarray(ring, np.float64)
    if _signed_area(ring) < 0:
        ring = ring[::-1]
    k = len(ring)
    bottom = np.c_[ring[:, 0], np.zeros(k), ring[:, 1]]
    top = np.c_[ring[:, 0], np.full(k, height), ring[:, 1]]
    verts = np.concatenate([bottom, top])
    faces = []
    for i in range(k):
        j = (i + 1) % k
        faces += [(i, k + j, j), (i, k + i, k + j)]
    roof = _triangulate(ring)
    faces += [(k + a, k + c, k + b) for a, b, c in roof]
    return trimesh.Trimesh(verts, np.array(faces), process=False)


def _signed_area(ring: np.ndarray) -> float:
    x, z = ring[:, 0], ring[:, 1]
    return 0.5 * float(np.dot(x, np.roll(z, -1)) - np.dot(np.roll(x, -1), z))


def _triangulate(ring: np.ndarray) -> list[tuple[int, int, int]]:
    """Ear clipping of a simple polygon with positive signed area (x, z)."""
    idx = list(range(len(ring)))
    tris = []
    guard = 0
    while len(idx) > 3 and guard < 10 * len(ring) ** 2:
        guard += 1
        for n in range(len(idx)):
            a, b, c = idx[n - 1], idx[n], idx[(n + 1) % len(idx)]
            pa, pb, pc = ring[a], ring[b], ring[c]
            cross = (pb[0] - pa[0]) * (pc[1] - pa[1]) - (pb[1] - pa[1]) * (pc[0] - pa[0])
            if cross <= 0:
                continue
            inside = any(_in_triangle(ring[p], pa, pb, pc) for p in idx if p not in (a, b, c))
            if not inside:
                tris.append((a, b, c))
                idx.pop(n)
                break
        else:
            break
    if len(idx) == 3:
        tris.append(tuple(idx))
    return tris


def _in_triangle(p, a, b, c) -> bool:
    def side(u, v, w):
        return (v[0] - u[0]) * (w[1] - u[1]) - (v[1] - u[1]) * (w[0] - u[0])

    return side(a, b, p) > 0 and side(b, c, p) > 0 and side(c, a, p) > 0


def _recentred(footprints: list[np.ndarray], heights, name: str, margin: float = 0.0) -> City:
    """City with footprints moved so the centre of their bounding box is the local origin."""
    if not footprints:
        raise InvalidValueError(f"city {name!r} has no footprints")
    allpts = np.concatenate(footprints)
    lo, hi = allpts.min(axis=0) - margin, allpts.max(axis=0) + margin
    centre = 0.5 * (lo + hi)
    local = [f - centre for f in footprints]
    half = 0.5 * (hi - lo)
    return City(local, heights, [-half[0], -half[1], half[0], half[1]], [centre[0], 0.0, centre[1]], name=name)


def load_city(path: str | os.PathLike, margin: float = 10.0) -> City:
    """Load a city mesh, GeoJSON footprints or an ``.npz`` of rings (see the module docstring)."""
    source = Path(path)
    if not source.is_file():
        raise InvalidValueError(f"city {str(source)!r} does not exist")
    suffix = source.suffix.lower()
    if suffix in (".geojson", ".json"):
        return _load_geojson(source, margin)
    if suffix == ".npz":
        return _load_npz(source, margin)
    try:
        loaded = trimesh.load(str(source), force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise InvalidValueError(f"cannot read city mesh {str(source)!r}: {exc}") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise InvalidValueError(f"city mesh {str(source)!r} has no triangles")
    v = np.asarray(loaded.vertices, np.float64)
    if not np.isfinite(v).all():
        raise InvalidValueError(f"city mesh {str(source)!r} has NaN or infinite vertices")
    lo, hi = v.min(axis=0), v.max(axis=0)
    centre = np.array([0.5 * (lo[0] + hi[0]), lo[1], 0.5 * (lo[2] + hi[2])])
    mesh = trimesh.Trimesh(v - centre, np.asarray(loaded.faces), process=False)
    half = 0.5 * (hi - lo)
    return City([], [], [-half[0], -half[2], half[0], half[2]], centre, mesh, name=source.stem)


def _load_geojson(source: Path, margin: float) -> City:
    try:
        data = json.loads(source.read_text())
        features = data["features"] if data.get("type") == "FeatureCollection" else [data]
    except (ValueError, KeyError, AttributeError, UnicodeDecodeError) as exc:
        raise InvalidValueError(f"city {str(source)!r} is not GeoJSON: {exc}") from None
    rings, heights = [], []
    for i, feature in enumerate(features):
        geometry = feature.get("geometry") or {}
        props = feature.get("properties") or {}
        if geometry.get("type") not in ("Polygon", "MultiPolygon"):
            continue
        if "height" not in props:
            raise InvalidValueError(f"city {str(source)!r}: feature {i} has no 'height' property")
        height = float(props["height"])
        polygons = geometry["coordinates"] if geometry["type"] == "MultiPolygon" else [geometry["coordinates"]]
        for polygon in polygons:
            outer = np.asarray(polygon[0], np.float64)[:, :2]
            if len(outer) > 3 and np.allclose(outer[0], outer[-1]):
                outer = outer[:-1]
            rings.append(np.c_[outer[:, 0], -outer[:, 1]])  # GeoJSON north (+y) is our -Z
            heights.append(height)
    return _recentred(rings, heights, source.stem, margin)


def _load_npz(source: Path, margin: float) -> City:
    try:
        with np.load(source, allow_pickle=False) as data:
            rings, offsets, heights = data["rings"], data["offsets"], data["heights"]
    except KeyError as exc:
        raise InvalidValueError(f"city {str(source)!r} lacks the array {exc}") from None
    except Exception as exc:  # zip and format errors
        raise InvalidValueError(f"cannot read city {str(source)!r}: {exc}") from None
    offsets = np.asarray(offsets, np.int64)
    if rings.ndim != 2 or rings.shape[1] != 2 or offsets.ndim != 1 or len(offsets) != len(heights) + 1:
        raise InvalidValueError(f"city {str(source)!r}: need rings (m, 2), offsets (k + 1,), heights (k,)")
    if offsets[0] != 0 or offsets[-1] != len(rings) or (np.diff(offsets) < 3).any():
        raise InvalidValueError(f"city {str(source)!r}: offsets must start at 0, end at len(rings), rings >= 3")
    footprints = [rings[a:b] for a, b in zip(offsets[:-1], offsets[1:])]
    return _recentred(footprints, heights, source.stem, margin)
