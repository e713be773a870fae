"""The impostor database of one character template, and its file format.

Records are indexed ``keyframe * layout.count + view`` and each is directly
drawable: atlas page, UV rectangle, the quad's 4 corners in the character
frame (corner i carries UV corner i: (u0, v0), (u1, v0), (u1, v1), (u0, v1)),
and the plane normal. Mirrored records (the optional mirroring of a
left-right symmetric walker) reuse another record's pixels with U flipped
and corners mirrored in x; the draw code only has to flip the x of the
baked normals (``mirrored``), since those were baked for the mirror image.

File: one ``.npz`` holding a JSON header (format, version, bake parameters,
memory figures, SHA-256 of every array) and the arrays; written atomically.
A truncated, corrupt or other-version file raises :class:`DatabaseError`.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from engine.atomic import atomic_write
from engine.character.model import CharacterModel
from engine.errors import EngineError
from engine.impostor.layouts import ViewLayout, layout_from_params
from engine.impostor.plane import corner_depths

FORMAT = "throng-impostors"
VERSION = 1
RECORD_ARRAYS = ("page", "rect", "uv", "corners", "normal", "plane_depth", "mirrored", "source")
MODEL_ARRAYS = ("vertices", "faces", "albedo", "region")  # the source model's, stored as model_<name>


def is_database(path: str | os.PathLike) -> bool:
    """Whether ``path`` is an .npz that holds an impostor database header (cheap: reads no page)."""
    try:
        data = np.load(path, allow_pickle=False)
        if isinstance(data, np.ndarray):
            return False
        with data:
            return "header" in data.files and json.loads(bytes(data["header"]).decode()).get("format") == FORMAT
    except Exception:  # not an archive, damaged: not a database for this question
        return False


class DatabaseError(EngineError):
    """An impostor database file that cannot be used (missing, corrupt, truncated, wrong version)."""


@dataclass
class ImpostorDatabase:
    """Baked impostors of one template.

    Per record (N = keyframes * layout.count): ``page`` (N,) int16, -1 when
    nothing was visible; ``rect`` (N, 4) int32 x, y, w, h in page pixels;
    ``uv`` (N, 4) float32 u0, v0, u1, v1; ``corners`` (N, 4, 3) float32;
    ``normal`` (N, 3) float32 plane normal; ``plane_depth`` (N,) float32
    signed distance of the plane from ``centre`` along the sampling
    direction, m; ``mirrored`` (N,) bool; ``source`` (N,) int32 record whose
    pixels are shown. Pages: ``albedo_pages`` and ``normal_pages``, lists of
    (h, w, 4) uint8, row 0 at the bottom (GL order). ``model``: the source
    template, stored with the database so a baked file is enough to run a
    crowd (polygons for near agents, impostors for the rest).
    """

    layout: ViewLayout
    keyframes: int
    params: dict
    centre: np.ndarray
    radius: float
    region_names: tuple[str, ...]
    cycle_length: float
    albedo_pages: list[np.ndarray]
    normal_pages: list[np.ndarray]
    page: np.ndarray
    rect: np.ndarray
    uv: np.ndarray
    corners: np.ndarray
    normal: np.ndarray
    plane_depth: np.ndarray
    mirrored: np.ndarray
    source: np.ndarray
    info: dict = field(default_factory=dict)
    model: CharacterModel | None = None  # the source model, so near agents can be drawn as polygons

    def __post_init__(self) -> None:
        self.validate()

    @property
    def count(self) -> int:
        """Number of records N."""
        return len(self.page)

    def validate(self) -> None:
        """Raise :class:`DatabaseError` naming the first field that is inconsistent or out of range.

        Every index the renderer follows (page, rect, source, keyframe) is
        checked against what it indexes, so a forged file never reaches a
        kernel or a shader with an index outside its arrays.
        """
        def need(ok: bool, what: str) -> None:
            if not ok:
                raise DatabaseError(f"impostor database: {what}")

        need(isinstance(self.layout, ViewLayout), f"layout {self.layout!r} is not a view layout")
        need(isinstance(self.keyframes, int) and self.keyframes >= 1, f"keyframes {self.keyframes!r} must be >= 1")
        n = self.keyframes * self.layout.count
        pages = len(self.albedo_pages)
        need(pages >= 1 and len(self.normal_pages) == pages, f"{pages} albedo pages but {len(self.normal_pages)} normal")
        for i, (a, b) in enumerate(zip(self.albedo_pages, self.normal_pages)):
            need(isinstance(a, np.ndarray) and a.ndim == 3 and a.shape[2] == 4 and a.dtype == np.uint8
                 and min(a.shape[:2]) >= 1, f"albedo page {i} must be (h, w, 4) uint8")
            need(isinstance(b, np.ndarray) and b.shape == a.shape and b.dtype == np.uint8,
                 f"normal page {i} must match its albedo page {a.shape}")
        shapes = {"page": (n,), "rect": (n, 4), "uv": (n, 4), "corners": (n, 4, 3), "normal": (n, 3),
                  "plane_depth": (n,), "mirrored": (n,), "source": (n,)}
        for name, shape in shapes.items():
            value = getattr(self, name)
            need(isinstance(value, np.ndarray) and value.shape == shape,
                 f"{name} must have shape {shape} ({self.keyframes} keyframes x {self.layout.count} views), "
                 f"got {getattr(value, 'shape', None)}")
        for name in ("page", "rect", "source"):
            need(getattr(self, name).dtype.kind in "iu", f"{name} must be integers")
        for name in ("uv", "corners", "normal", "plane_depth"):
            value = getattr(self, name)
            need(value.dtype.kind == "f" and np.isfinite(value).all(), f"{name} must be finite floats")
        need(self.mirrored.dtype == np.bool_, "mirrored must be bool")
        need(bool(((self.page >= -1) & (self.page < pages)).all()), f"page indices must be in -1..{pages - 1}")
        need(bool(((self.source >= 0) & (self.source < n)).all()), f"source records must be in 0..{n - 1}")
        need(bool(((self.uv >= 0) & (self.uv <= 1)).all()), "uv must be within [0, 1]")
        drawn = self.page >= 0
        if drawn.any():
            sizes = np.array([p.shape[:2] for p in self.albedo_pages])[self.page[drawn]]  # (m, 2) h, w
            x, y, w, h = self.rect[drawn].T
            need(bool(((x >= 0) & (y >= 0) & (w >= 0) & (h >= 0) & (x + w <= sizes[:, 1])
                       & (y + h <= sizes[:, 0])).all()), "rectangles must lie inside their pages")
        centre = np.asarray(self.centre)
        need(centre.shape == (3,) and np.isfinite(centre).all(), f"centre must be 3 finite numbers, got {centre}")
        need(isinstance(self.radius, float) and np.isfinite(self.radius) and self.radius > 0,
             f"radius {self.radius!r} must be a positive number")
        need(isinstance(self.params, dict), "params must be a mapping")
        kept = self.params.get("kept_keyframes")
        need(isinstance(kept, list) and len(kept) == self.keyframes and all(
            isinstance(k, int) and not isinstance(k, bool) and k >= 0 for k in kept),
            f"params.kept_keyframes must list {self.keyframes} keyframe indices, got {kept!r}")
        for key, kind in (("image_size", int), ("distance", (int, float))):
            value = self.params.get(key)
            need(isinstance(value, kind) and not isinstance(value, bool) and np.isfinite(value) and value > 0,
                 f"params.{key} must be a positive number, got {value!r}")
        need(isinstance(self.region_names, tuple) and all(isinstance(r, str) for r in self.region_names)
             and 1 <= len(self.region_names) <= 255, "region_names must be 1..255 strings")
        need(isinstance(self.cycle_length, float) and np.isfinite(self.cycle_length) and self.cycle_length >= 0,
             f"cycle_length {self.cycle_length!r} must be finite and >= 0")
        if self.model is not None:
            need(isinstance(self.model, CharacterModel), "model must be a CharacterModel")
            need(max(kept) < self.model.keyframes, f"kept keyframes {kept} exceed the model's {self.model.keyframes}")

    def record(self, keyframe: int, view: int) -> int:
        """Record index of (keyframe, view sample)."""
        return keyframe * self.layout.count + view

    @property
    def tight_bytes(self) -> int:
        """Bytes of the packed pages (both images)."""
        return int(sum(p.nbytes for p in self.albedo_pages) + sum(p.nbytes for p in self.normal_pages))

    @property
    def grid_bytes(self) -> int:
        """Bytes of the same samples stored uncropped on a regular grid (both images)."""
        size = int(self.params["image_size"])
        return int(self.count * size * size * 4 * 2)

    def corner_depths(self) -> np.ndarray:
        """(N, 4) float32 depth of each corner from its bake eye over the bake distance (projective uv)."""
        views = np.arange(self.count) % self.layout.count
        return corner_depths(self.corners, self.layout.decode(views), self.centre, float(self.params["distance"]))

    def group_pages(self) -> list[list[int]]:
        """Pages touched by each texture group, in group order (0 = farthest agents)."""
        groups = np.tile(self.layout.groups(), self.keyframes)
        pages = self.page[self.source]
        return [sorted(set(pages[(groups == g) & (pages >= 0)].tolist())) for g in range(self.layout.lod_levels)]

    # -- files ------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> None:
        """Write the database to ``path`` atomically (compressed .npz)."""
        arrays = {name: getattr(self, name) for name in RECORD_ARRAYS}
        arrays["centre"] = np.asarray(self.centre, np.float64)
        for i, (a, n) in enumerate(zip(self.albedo_pages, self.normal_pages)):
            arrays[f"albedo_{i}"], arrays[f"normal_{i}"] = a, n
        if self.model is not None:
            for key in MODEL_ARRAYS:
                arrays[f"model_{key}"] = getattr(self.model, key)
        header = {
            "format": FORMAT,
            "version": VERSION,
            "layout": self.layout.params(),
            "keyframes": int(self.keyframes),
            "pages": len(self.albedo_pages),
            "params": self.params,
            "radius": float(self.radius),
            "region_names": list(self.region_names),
            "cycle_length": float(self.cycle_length),
            "info": self.info,
            "model": None if self.model is None else {"name": self.model.name,
                                                      "region_names": list(self.model.region_names),
                                                      "cycle_length": float(self.model.cycle_length)},
            "checksums": {k: _checksum(v) for k, v in sorted(arrays.items())},
        }
        arrays["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **arrays)
        with atomic_write(path) as handle:
            handle.write(buffer.getvalue())

    @classmethod
    def load(cls, path: str | os.PathLike) -> ImpostorDatabase:
        """Read and verify a database written by :meth:`save`; any defect raises :class:`DatabaseError`."""
        name = os.fspath(path)
        if not Path(name).is_file():
            raise DatabaseError(f"impostor database {name!r} does not exist")
        try:
            return cls._load(name)
        except DatabaseError as exc:
            raise DatabaseError(str(exc).replace("impostor database:", f"impostor database {name!r}:", 1)) from None
        except MemoryError:
            raise
        except Exception as exc:  # zlib, zip, npy-format and JSON errors of a damaged file all mean "unusable"
            raise DatabaseError(f"impostor database {name!r} is damaged ({type(exc).__name__}: {exc})") from None

    @classmethod
    def _load(cls, name: str) -> ImpostorDatabase:
        try:
            data = np.load(name, allow_pickle=False)
            if isinstance(data, np.ndarray):  # an .npy under another name
                raise DatabaseError(f"impostor database {name!r} is a single array, not an .npz archive")
            with data:
                arrays = {k: data[k] for k in data.files}
        except (zipfile.BadZipFile, OSError, ValueError, EOFError, zipfile.LargeZipFile) as exc:
            raise DatabaseError(f"impostor database {name!r} is truncated or not an .npz file: {exc}") from None
        try:
            header = json.loads(bytes(np.asarray(arrays.pop("header"), np.uint8)).decode())
        except (KeyError, ValueError, TypeError) as exc:
            raise DatabaseError(f"impostor database {name!r} has no readable header: {exc}") from None
        if not isinstance(header, dict) or header.get("format") != FORMAT:
            raise DatabaseError(f"{name!r} is not an impostor database")
        if header.get("version") != VERSION:
            raise DatabaseError(f"impostor database {name!r} is version {header.get('version')!r}; "
                                f"this engine reads version {VERSION}: bake it again")
        expected = header.get("checksums")
        if not isinstance(expected, dict) or sorted(expected) != sorted(arrays):
            missing = sorted(set(expected or {}) - set(arrays)) if isinstance(expected, dict) else "all"
            raise DatabaseError(f"impostor database {name!r} is missing arrays {missing} or lists others")
        for key, digest in expected.items():
            if _checksum(arrays[key]) != digest:
                raise DatabaseError(f"impostor database {name!r} is corrupt: checksum of {key!r} does not match")
        pages = header.get("pages")
        if isinstance(pages, bool) or not isinstance(pages, int) or not 1 <= pages <= 4096:
            raise DatabaseError(f"impostor database {name!r}: header pages {pages!r} is not a page count")
        for key in ("albedo", "normal"):
            if any(f"{key}_{i}" not in arrays for i in range(pages)):
                raise DatabaseError(f"impostor database {name!r}: header lists {pages} pages, the file has fewer")
        for key in ("layout", "params", "info"):
            if not isinstance(header.get(key, {}), dict):
                raise DatabaseError(f"impostor database {name!r}: header {key} is not a mapping")
        keyframes, radius = header.get("keyframes"), header.get("radius")
        if isinstance(keyframes, bool) or not isinstance(keyframes, int):
            raise DatabaseError(f"impostor database {name!r}: header keyframes {keyframes!r} is not an integer")
        if isinstance(radius, bool) or not isinstance(radius, (int, float)):
            raise DatabaseError(f"impostor database {name!r}: header radius {radius!r} is not a number")
        names, cycle = header.get("region_names"), header.get("cycle_length")
        if not isinstance(names, list) or (isinstance(cycle, bool) or not isinstance(cycle, (int, float))):
            raise DatabaseError(f"impostor database {name!r}: header region names or cycle length are malformed")
        try:
            layout = layout_from_params(header["layout"])
        except EngineError as exc:
            raise DatabaseError(f"impostor database {name!r}: {exc}") from None
        model, about = None, header.get("model")
        if about is not None:
            try:
                model = CharacterModel(*(arrays[f"model_{key}"] for key in MODEL_ARRAYS),
                                       region_names=tuple(about["region_names"]),
                                       cycle_length=float(about["cycle_length"]), name=str(about["name"]))
            except (EngineError, KeyError, TypeError, ValueError) as exc:
                raise DatabaseError(f"impostor database {name!r}: its stored source model is unusable: {exc}") from None
        return cls(
            layout=layout,
            keyframes=keyframes,
            params=header["params"],
            centre=arrays["centre"],
            radius=float(radius),
            region_names=tuple(names),
            cycle_length=float(cycle),
            albedo_pages=[arrays[f"albedo_{i}"] for i in range(pages)],
            normal_pages=[arrays[f"normal_{i}"] for i in range(pages)],
            info=header.get("info", {}),
            model=model,
            **{k: arrays[k] for k in RECORD_ARRAYS},
        )


def _checksum(array: np.ndarray) -> str:
    digest = hashlib.sha256()
    digest.update(f"{array.dtype.str}{array.shape}".encode())
    digest.update(np.ascontiguousarray(array).tobytes())
    return digest.hexdigest()
