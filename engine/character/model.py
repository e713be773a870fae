"""A character template: one mesh topology, several keyframe poses, colour regions.

Frame: Y up, metres, the character facing +Z with its feet on y = 0 and its
vertical axis through x = z = 0. Vertex attributes (albedo, region) are
shared by all keyframes; only positions (and so normals) change.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np

from engine.errors import InvalidValueError

REGION_NAMES: tuple[str, ...] = ("skin", "hair", "shirt", "trousers", "shoes")
MAX_REGIONS = 255  # region + 1 is stored in an 8-bit alpha channel, 0 meaning empty


@dataclass
class CharacterModel:
    """Keyframed, region-coloured mesh.

    Parameters
    ----------
    vertices : (F, V, 3) float32
        Vertex positions of the F keyframes, in the character frame.
    faces : (T, 3) int32
        Triangles, counter-clockwise seen from outside.
    albedo : (V, 3) float32
        Base colour in [0, 1]; the agent's palette multiplies it per region.
    region : (V,) uint8
        Region index of each vertex, below ``len(region_names)``.
    region_names : tuple of str
        Name of each region.
    cycle_length : float
        Metres walked per animation cycle (0 for a cycle that does not walk);
        the animation clock uses it so feet do not slide.
    name : str
        Human-readable name.
    """

    vertices: np.ndarray
    faces: np.ndarray
    albedo: np.ndarray
    region: np.ndarray
    region_names: tuple[str, ...] = REGION_NAMES
    cycle_length: float = 0.0
    name: str = "character"
    _normals: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float32)
        self.faces = np.ascontiguousarray(self.faces, dtype=np.int32)
        self.albedo = np.ascontiguousarray(self.albedo, dtype=np.float32)
        self.region = np.ascontiguousarray(self.region, dtype=np.uint8)
        self.region_names = tuple(self.region_names)
        v, f = self.vertices, self.faces
        if v.ndim != 3 or v.shape[2] != 3 or v.shape[0] < 1 or v.shape[1] < 3:
            raise InvalidValueError(f"{self.name}: vertices must be (keyframes, V >= 3, 3), got {v.shape}")
        if not np.isfinite(v).all():
            raise InvalidValueError(f"{self.name}: vertices contain NaN or infinite values")
        if f.ndim != 2 or f.shape[1] != 3 or f.shape[0] < 1:
            raise InvalidValueError(f"{self.name}: faces must be (T >= 1, 3), got {f.shape}")
        if f.min() < 0 or f.max() >= v.shape[1]:
            raise InvalidValueError(f"{self.name}: face indices outside 0..{v.shape[1] - 1}")
        if self.albedo.shape != (v.shape[1], 3):
            raise InvalidValueError(f"{self.name}: albedo must be ({v.shape[1]}, 3), got {self.albedo.shape}")
        if self.region.shape != (v.shape[1],):
            raise InvalidValueError(f"{self.name}: region must be ({v.shape[1]},), got {self.region.shape}")
        if not 1 <= len(self.region_names) <= MAX_REGIONS:
            raise InvalidValueError(f"{self.name}: 1..{MAX_REGIONS} regions allowed, got {len(self.region_names)}")
        if self.region.max() >= len(self.region_names):
            raise InvalidValueError(f"{self.name}: region index {self.region.max()} has no name")
        if not np.isfinite(self.cycle_length) or self.cycle_length < 0:
            raise InvalidValueError(f"{self.name}: cycle_length must be finite and >= 0, got {self.cycle_length}")
        np.clip(self.albedo, 0.0, 1.0, out=self.albedo)

    @property
    def keyframes(self) -> int:
        """Number of keyframes F."""
        return self.vertices.shape[0]

    @property
    def triangles(self) -> int:
        """Number of triangles T."""
        return self.faces.shape[0]

    @property
    def normals(self) -> np.ndarray:
        """Area-weighted vertex normals (F, V, 3) float32, unit length."""
        if self._normals is None:
            self._normals = vertex_normals(self.vertices, self.faces)
        return self._normals

    def bounds(self) -> np.ndarray:
        """Axis-aligned box (2, 3) over every keyframe: min and max corners."""
        flat = self.vertices.reshape(-1, 3)
        return np.stack([flat.min(axis=0), flat.max(axis=0)])

    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        """Centre (3,) of the box over all keyframes and the radius enclosing every vertex."""
        lo, hi = self.bounds()
        centre = 0.5 * (lo + hi)
        radius = float(np.linalg.norm(self.vertices.reshape(-1, 3) - centre, axis=1).max())
        return centre.astype(np.float64), radius

    def content_hash(self) -> str:
        """SHA-256 of everything that affects a bake."""
        digest = hashlib.sha256()
        for array in (self.vertices, self.faces, self.albedo, self.region):
            digest.update(str(array.shape).encode())
            digest.update(array.tobytes())
        digest.update("|".join(self.region_names).encode())
        digest.update(repr(float(self.cycle_length)).encode())
        return digest.hexdigest()


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals (F, V, 3) of keyframes (F, V, 3); (0, 1, 0) where undefined."""
    tri = vertices[:, faces]  # (F, T, 3, 3)
    face_n = np.cross(tri[:, :, 1] - tri[:, :, 0], tri[:, :, 2] - tri[:, :, 0])  # length = 2 * area
    out = np.zeros_like(vertices, dtype=np.float64)
    for corner in range(3):
        for k in range(vertices.shape[0]):
            np.add.at(out[k], faces[:, corner], face_n[k])
    length = np.linalg.norm(out, axis=2, keepdims=True)
    out = np.where(length > 0, out / np.where(length > 0, length, 1), np.array([0.0, 1.0, 0.0]))
    return out.astype(np.float32)
