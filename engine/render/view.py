"""Cameras (perspective and orthographic): where the eye is, and the camera-relative matrices.

Rendering is camera-relative: every position is taken relative to the eye
in float64 before it becomes float32, so precision does not depend on how
far the scene is from its origin. ``view_rel`` is the view matrix of a
camera at the origin looking along ``target - eye``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from engine.camera import look_at, orthographic, perspective
from engine.errors import InvalidValueError


@dataclass
class Camera:
    """Perspective camera: eye and target (3,) float64, vertical fov (rad), image size in pixels."""

    orthographic = False

    eye: np.ndarray = field(default_factory=lambda: np.array([0.0, 40.0, -80.0]))
    target: np.ndarray = field(default_factory=lambda: np.zeros(3))
    fovy: float = math.radians(50.0)
    width: int = 1024
    height: int = 768
    near: float = 0.3
    far: float = 3000.0
    up: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0, 0.0]))

    def __post_init__(self) -> None:
        self.eye = np.asarray(self.eye, np.float64).reshape(3)
        self.target = np.asarray(self.target, np.float64).reshape(3)
        self.up = np.asarray(self.up, np.float64).reshape(3)
        if not (np.isfinite(self.eye).all() and np.isfinite(self.target).all()):
            raise InvalidValueError(f"camera eye {self.eye} and target {self.target} must be finite")
        if self.width < 1 or self.height < 1:
            raise InvalidValueError(f"image size {self.width} x {self.height} must be positive")

    @property
    def aspect(self) -> float:
        return self.width / self.height

    def direction(self) -> np.ndarray:
        """Unit view direction (3,); +Z if eye and target coincide."""
        d = self.target - self.eye
        n = np.linalg.norm(d)
        return d / n if n > 0 else np.array([0.0, 0.0, 1.0])

    def view_rel(self) -> np.ndarray:
        """View matrix (4, 4) of the camera moved to the origin."""
        return look_at(np.zeros(3), self.direction(), self.up)

    def projection(self) -> np.ndarray:
        return perspective(self.fovy, self.aspect, self.near, self.far)

    def towards_eye(self, offset: np.ndarray) -> np.ndarray:
        """Directions (n, 3) from camera-relative points ``offset`` towards the eye."""
        return -np.asarray(offset, np.float64)

    def view_proj_rel(self) -> np.ndarray:
        """Projection times camera-relative view (4, 4)."""
        return self.projection() @ self.view_rel()

    def frustum_planes_rel(self) -> np.ndarray:
        """Planes (6, 4) (a, b, c, d), unit normals pointing inside, for camera-relative points."""
        m = self.view_proj_rel()
        planes = np.array([m[3] + m[0], m[3] - m[0], m[3] + m[1], m[3] - m[1], m[3] + m[2], m[3] - m[2]])
        return planes / np.linalg.norm(planes[:, :3], axis=1, keepdims=True)


def orbit(centre: np.ndarray, radius: float, height: float, angle: float, width: int = 1024,
          height_px: int = 768) -> Camera:
    """A camera on a circle of ``radius`` around ``centre``, ``height`` above it, looking at the centre."""
    centre = np.asarray(centre, np.float64)
    eye = centre + np.array([radius * math.sin(angle), height, radius * math.cos(angle)])
    return Camera(eye=eye, target=centre, width=width, height=height_px)


@dataclass
class OrthoCamera(Camera):
    """Orthographic camera (a light's or a map's view): ``half_height`` m of world above and below the axis.

    Every point sees the eye along the same direction, ``-direction()``;
    ``eye`` is where the view volume starts (the near plane is ``near`` m
    in front of it).
    """

    half_height: float = 100.0
    near: float = 0.0
    orthographic = True

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (math.isfinite(self.half_height) and self.half_height > 0):
            raise InvalidValueError(f"orthographic half height must be positive, got {self.half_height}")

    def projection(self) -> np.ndarray:
        return orthographic(self.half_height * self.aspect, self.half_height, self.near, self.far)

    def towards_eye(self, offset: np.ndarray) -> np.ndarray:
        return np.broadcast_to(-self.direction(), np.shape(offset)).copy()
