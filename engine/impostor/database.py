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
from engine.errors import EngineError
from engine.impostor.layouts import ViewLayout, layout_from_params

FORMAT = "throng-impostors"
VERSION = 1
RECORD_ARRAYS = ("page", "rect", "uv", "corners", "normal", "plane_depth", "mirrored", "source")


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
    (h, w, 4) uint8, row 0 at the bottom (GL order).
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

    @property
    def count(self) -> int:
        """Number of records N."""
        return len(self.page)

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
            "checksums": {k: _checksum(v) for k, v in sorted(arrays.items())},
        }
        arrays["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **arrays)
        with atomic_write(path) as handle:
            handle.write(buffer.getvalue())

    @classmethod
    def load(cls, path: str | os.PathLike) -> ImpostorDatabase:
        """Read and verify a database written by :meth:`save`."""
        name = os.fspath(path)
        if not Path(name).is_file():
            raise DatabaseError(f"impostor database {name!r} does not exist")
        try:
            with np.load(name, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except (zipfile.BadZipFile, OSError, ValueError, EOFError, zipfile.LargeZipFile) as exc:
            raise DatabaseError(f"impostor database {name!r} is truncated or not an .npz file: {exc}") from None
        try:
            header = json.loads(bytes(arrays.pop("header")).decode())
        except (KeyError, ValueError) as exc:
            raise DatabaseError(f"impostor database {name!r} has no readable header: {exc}") from None
        if header.get("format") != FORMAT:
            raise DatabaseError(f"{name!r} is not an impostor database (format {header.get('format')!r})")
        if header.get("version") != VERSION:
            raise DatabaseError(f"impostor database {name!r} is version {header.get('version')!r}; "
                                f"this engine reads version {VERSION}: bake it again")
        expected = header.get("checksums", {})
        if sorted(expected) != sorted(arrays):
            raise DatabaseError(f"impostor database {name!r} is missing arrays {sorted(set(expected) - set(arrays))}")
        for key, digest in expected.items():
            if _checksum(arrays[key]) != digest:
                raise DatabaseError(f"impostor database {name!r} is corrupt: checksum of {key!r} does not match")
        pages = int(header["pages"])
        return cls(
            layout=layout_from_params(header["layout"]),
            keyframes=int(header["keyframes"]),
            params=header["params"],
            centre=arrays["centre"],
            radius=float(header["radius"]),
            region_names=tuple(header["region_names"]),
            cycle_length=float(header["cycle_length"]),
            albedo_pages=[arrays[f"albedo_{i}"] for i in range(pages)],
            normal_pages=[arrays[f"normal_{i}"] for i in range(pages)],
            info=header.get("info", {}),
            **{k: arrays[k] for k in RECORD_ARRAYS},
        )


def _checksum(array: np.ndarray) -> str:
    digest = hashlib.sha256()
    digest.update(f"{array.dtype.str}{array.shape}".encode())
    digest.update(np.ascontiguousarray(array).tobytes())
    return digest.hexdigest()
