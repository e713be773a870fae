"""A city: extruded footprints (buildings, walls, platforms) on flat ground, or a mesh.

Coordinates are local to the city (right-handed, Y up, metres); ``origin``
(float64) is where the local origin lies in the source's coordinates, so a
city 100 km from its source's origin is simulated near zero and with the
same float32 precision as one at the origin.

Loaders:

- a mesh (OBJ, GLB, ... through trimesh), with ``up`` naming its up axis
  (``"z"`` for most GIS and CAD exports); a mesh taller than it is wide or
  deep gives an AssetWarning (a city on its side);
- GeoJSON polygons (OpenStreetMap exports included) whose height comes from
  ``height`` (a number, or a string with a unit: ``"12"``, ``"12 m"``,
  ``"40 ft"``, ``"40'"``) or else ``building:levels`` times
  ``METRES_PER_LEVEL`` (3 m, stated); a feature with neither, or with an
  unreadable value, is an error naming the feature;
- an ``.npz`` with ``rings`` (m, 2) map vertices, ``offsets`` (k + 1,) the
  start of each ring, ``heights`` (k,), and optionally ``axes``: ``"xy"``
  (the default: map x/y as in GeoJSON) or ``"xz"`` (already scene x/z).

Map x/y (GeoJSON, and ``.npz`` by default) become our x/-z: north is -Z.
"""

from __future__ import annotations

import json
import math
import os
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from engine.errors import AssetWarning, InvalidValueError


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
        self.loaded_mesh = self.mesh_data is not None  # False: mesh() extrudes the footprints (and caches it)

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


METRES_PER_LEVEL = 3.0
NPZ_KEYS = ("rings", "offsets", "heights")
_UNITS = {"": 1.0, "m": 1.0, "meter": 1.0, "meters": 1.0, "metre": 1.0, "metres": 1.0,
          "ft": 0.3048, "feet": 0.3048, "foot": 0.3048, "'": 0.3048}
_UP_TURNS = {"y": np.eye(3), "z": np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]]),
             "x": np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]])}


def load_city(path: str | os.PathLike, margin: float = 10.0, up: str = "y") -> City:
    """Load a city mesh, GeoJSON footprints or an ``.npz`` of rings (see the module docstring)."""
    source = Path(path)
    if not source.is_file():
        raise InvalidValueError(f"city {str(source)!r} does not exist")
    if up not in _UP_TURNS:
        raise InvalidValueError(f"city up axis must be one of {sorted(_UP_TURNS)}, got {up!r}")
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
    v = v @ _UP_TURNS[up].T
    lo, hi = v.min(axis=0), v.max(axis=0)
    extent = hi - lo
    if extent[1] > min(extent[0], extent[2]):  # a city is wider and deeper than it is tall
        warnings.warn(f"city mesh {str(source)!r} is {extent[1]:.0f} m tall but {extent[0]:.0f} x {extent[2]:.0f} m "
                      f"across: is its up axis right (--city-up)?", AssetWarning, stacklevel=2)
    centre = np.array([0.5 * (lo[0] + hi[0]), lo[1], 0.5 * (lo[2] + hi[2])])
    mesh = trimesh.Trimesh(v - centre, np.asarray(loaded.faces), process=False)
    half = 0.5 * (hi - lo)
    return City([], [], [-half[0], -half[2], half[0], half[2]], centre, mesh, name=source.stem)


def _load_geojson(source: Path, margin: float) -> City:
    try:
        data = json.loads(source.read_text())
        features = data["features"] if data.get("type") == "FeatureCollection" else [data]
        if not isinstance(features, list):
            raise ValueError("'features' is not a list")
    except (ValueError, KeyError, AttributeError, UnicodeDecodeError) as exc:
        raise InvalidValueError(f"city {str(source)!r} is not GeoJSON: {exc}") from None
    rings, heights = [], []
    for i, feature in enumerate(features):
        if not isinstance(feature, dict):
            raise InvalidValueError(f"city {str(source)!r}: feature {i} is not a GeoJSON object")
        geometry = feature.get("geometry") or {}
        props = feature.get("properties") or {}
        if not isinstance(geometry, dict) or not isinstance(props, dict):
            raise InvalidValueError(f"city {str(source)!r}: feature {i} has a malformed geometry or properties")
        if geometry.get("type") not in ("Polygon", "MultiPolygon"):
            continue
        where = f"city {str(source)!r}: feature {i}{_feature_name(feature, props)}"
        height = _feature_height(props, where)
        coordinates = geometry.get("coordinates")
        polygons = coordinates if geometry["type"] == "MultiPolygon" else [coordinates]
        if not isinstance(polygons, list):
            raise InvalidValueError(f"{where}: coordinates are not a list of polygons")
        for polygon in polygons:
            outer = _outer_ring(polygon, where)
            rings.append(np.c_[outer[:, 0], -outer[:, 1]])  # GeoJSON north (+y) is our -Z
            heights.append(height)
    return _recentred(rings, heights, source.stem, margin)


def _outer_ring(polygon: object, where: str) -> np.ndarray:
    """The outer ring (k >= 3, 2) of a GeoJSON polygon's coordinates, closing point dropped."""
    try:
        outer = np.asarray(polygon[0], np.float64)
    except (TypeError, ValueError, IndexError, KeyError):
        raise InvalidValueError(f"{where}: a polygon's outer ring is not a list of [x, y] points") from None
    if outer.ndim != 2 or outer.shape[1] < 2 or not np.isfinite(outer[:, :2]).all():
        raise InvalidValueError(f"{where}: a polygon's outer ring must be finite [x, y] points, got shape "
                                f"{outer.shape}")
    outer = outer[:, :2]
    if len(outer) > 3 and np.allclose(outer[0], outer[-1]):
        outer = outer[:-1]
    if len(outer) < 3:
        raise InvalidValueError(f"{where}: a polygon needs at least 3 distinct points, got {len(outer)}")
    return outer


def _feature_name(feature: dict, props: dict) -> str:
    name = props.get("name") or feature.get("id") or props.get("@id")
    return f" ({name})" if name else ""


def _feature_height(props: dict, where: str) -> float:
    """Height (m) of a footprint from ``height`` or ``building:levels`` (see the module docstring)."""
    raw = props.get("height")
    if raw is not None:
        if isinstance(raw, bool):
            raise InvalidValueError(f"{where}: height {raw!r} is not a length")
        if isinstance(raw, (int, float)):
            value = float(raw)
        else:
            match = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*([a-zA-Z']*)\s*", str(raw))
            if match is None or match.group(2).lower() not in _UNITS:
                raise InvalidValueError(f"{where}: height {raw!r} is not a number with a unit (m, ft)")
            value = float(match.group(1)) * _UNITS[match.group(2).lower()]
        if not (math.isfinite(value) and value > 0):
            raise InvalidValueError(f"{where}: height {raw!r} must be a positive length")
        return value
    levels = props.get("building:levels")
    if levels is not None:
        try:
            count = float(str(levels).strip())
        except ValueError:
            raise InvalidValueError(f"{where}: building:levels {levels!r} is not a number") from None
        if not (math.isfinite(count) and count > 0):
            raise InvalidValueError(f"{where}: building:levels {levels!r} must be positive")
        return count * METRES_PER_LEVEL
    raise InvalidValueError(f"{where} has neither 'height' nor 'building:levels'")


def _load_npz(source: Path, margin: float) -> City:
    try:
        with np.load(source, allow_pickle=False) as data:
            files = set(getattr(data, "files", ()))
            missing = [k for k in NPZ_KEYS if k not in files]
            if missing:
                raise InvalidValueError(f"city {str(source)!r} lacks {missing}: a city .npz holds rings (m, 2), "
                                        f"offsets (k + 1,), heights (k,) and optionally axes ('xy' or 'xz')")
            rings, offsets, heights = (np.asarray(data[k]) for k in NPZ_KEYS)
            axes = str(data["axes"]) if "axes" in files else "xy"
    except InvalidValueError:
        raise
    except Exception as exc:  # zip and format errors
        raise InvalidValueError(f"cannot read city {str(source)!r}: {exc}") from None
    if axes not in ("xy", "xz"):
        raise InvalidValueError(f"city {str(source)!r}: axes must be 'xy' (map) or 'xz' (scene), got {axes!r}")
    if rings.dtype.kind not in "iuf" or heights.dtype.kind not in "iuf" or offsets.dtype.kind not in "iu":
        raise InvalidValueError(f"city {str(source)!r}: rings and heights must be numbers, offsets integers")
    rings, heights = rings.astype(np.float64), heights.astype(np.float64)
    if rings.ndim == 2 and rings.shape[1] == 2 and axes == "xy":
        rings = np.c_[rings[:, 0], -rings[:, 1]]  # map north (+y) is our -Z, as in GeoJSON
    if not (np.isfinite(rings).all() and np.isfinite(heights).all()):
        raise InvalidValueError(f"city {str(source)!r}: rings and heights must be finite")
    offsets = np.asarray(offsets, np.int64)
    if rings.ndim != 2 or rings.shape[1] != 2 or offsets.ndim != 1 or len(offsets) != len(heights) + 1:
        raise InvalidValueError(f"city {str(source)!r}: need rings (m, 2), offsets (k + 1,), heights (k,)")
    if offsets[0] != 0 or offsets[-1] != len(rings) or (np.diff(offsets) < 3).any():
        raise InvalidValueError(f"city {str(source)!r}: offsets must start at 0, end at len(rings), rings >= 3")
    footprints = [rings[a:b] for a, b in zip(offsets[:-1], offsets[1:])]
    return _recentred(footprints, heights, source.stem, margin)
