"""Camera matrices (row-major float64 numpy; transpose when uploading to GL).

Conventions: right-handed, Y up, the camera looking along its -Z axis, clip
space as OpenGL's (depth -1..1).
"""

from __future__ import annotations

import math

import numpy as np

from engine.errors import InvalidValueError


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    """View matrix (4, 4) of a camera at ``eye`` looking at ``target``.

    ``up`` may be parallel to the view direction; then a perpendicular up
    is chosen (+Z, or +X if the view is along Z), so the matrix is always
    defined. ``eye == target`` raises.
    """
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye, target, up))
    forward = target - eye
    dist = np.linalg.norm(forward)
    if not math.isfinite(dist) or dist == 0.0:
        raise InvalidValueError(f"camera eye {eye} and target {target} must differ and be finite")
    forward /= dist
    right = np.cross(forward, up)
    if np.linalg.norm(right) < 1e-9 * max(np.linalg.norm(up), 1e-300):
        fallback = np.array([0.0, 0.0, 1.0]) if abs(forward[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        right = np.cross(forward, fallback)
    right /= np.linalg.norm(right)
    true_up = np.cross(right, forward)
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = right, true_up, -forward
    view[:3, 3] = -view[:3, :3] @ eye
    return view


def perspective(fovy: float, aspect: float, near: float, far: float) -> np.ndarray:
    """Projection matrix (4, 4); ``fovy`` in radians."""
    if not (0 < fovy < math.pi and aspect > 0 and 0 < near < far):
        raise InvalidValueError(f"bad perspective fovy={fovy} aspect={aspect} near={near} far={far}")
    f = 1.0 / math.tan(fovy / 2)
    proj = np.zeros((4, 4))
    proj[0, 0], proj[1, 1] = f / aspect, f
    proj[2, 2] = (far + near) / (near - far)
    proj[2, 3] = 2 * far * near / (near - far)
    proj[3, 2] = -1.0
    return proj


def orthographic(half_width: float, half_height: float, near: float, far: float) -> np.ndarray:
    """Orthographic projection (4, 4) of the box |x| <= half_width, |y| <= half_height, near <= -z <= far."""
    if not (half_width > 0 and half_height > 0 and 0 <= near < far):
        raise InvalidValueError(f"bad orthographic box {half_width} x {half_height}, near={near} far={far}")
    proj = np.eye(4)
    proj[0, 0], proj[1, 1] = 1.0 / half_width, 1.0 / half_height
    proj[2, 2] = -2.0 / (far - near)
    proj[2, 3] = -(far + near) / (far - near)
    return proj


def gl_bytes(matrix: np.ndarray) -> bytes:
    """Column-major float32 bytes of a row-major matrix, for a GLSL ``mat4`` uniform."""
    return np.ascontiguousarray(np.asarray(matrix, dtype=np.float32).T).tobytes()
