"""Where the impostor quad sits: the three planes of the thesis, and their error.

For one sample the baker knows the visible surface points (pixels
re-projected with the depth buffer). The quad lies on a plane:

- ``origin``: orthogonal to the sampling direction, through the character's
  origin (the thesis' first choice);
- ``displaced`` (default, the thesis' winner): orthogonal to the sampling
  direction, through the centroid depth of the visible points;
- ``pca``: least-squares plane of the visible points (the smallest principal
  axis as normal, oriented towards the eye).

The quad is the crop rectangle of the visible pixels cast from the bake eye
onto the plane (the smallest rectangle enclosing the projection of all
visible points). Its reprojection error is how far, on the screen of
another camera, each visible point appears from where it truly is.
"""

from __future__ import annotations

import numpy as np

from engine.errors import InvalidValueError

PLANES = ("displaced", "origin", "pca")


def fit_plane(points: np.ndarray, towards_eye: np.ndarray, kind: str = "displaced") -> tuple[np.ndarray, np.ndarray]:
    """Plane (point (3,), unit normal (3,)) for visible ``points`` (n, 3), n >= 1.

    towards_eye : (3,) unit sampling direction; the normal faces it.
    """
    v = np.asarray(towards_eye, dtype=np.float64)
    if kind == "origin":
        return np.zeros(3), v
    if kind == "displaced":
        centroid_depth = float(np.mean(points @ v))
        return centroid_depth * v, v
    if kind == "pca":
        centroid = points.mean(axis=0)
        if len(points) < 3:
            return centroid, v
        _, vectors = np.linalg.eigh(np.cov((points - centroid).T))
        normal = vectors[:, 0]
        return centroid, normal if normal @ v >= 0 else -normal
    raise InvalidValueError(f"unknown impostor plane {kind!r}; choose one of {PLANES}")


def cast_onto_plane(eye: np.ndarray, targets: np.ndarray, point: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Points (n, 3) where rays from ``eye`` through ``targets`` (n, 3) meet the plane.

    A ray parallel to the plane (possible only for a strongly tilted PCA
    plane) is clamped to a hit at the target itself.
    """
    d = targets - eye
    denom = d @ normal
    safe = np.abs(denom) > 1e-12
    t = np.where(safe, ((point - eye) @ normal) / np.where(safe, denom, 1.0), 1.0)
    return eye + t[:, None] * d


def project(points: np.ndarray, view_proj: np.ndarray, size: int) -> np.ndarray:
    """Pixel coordinates (n, 2) of points (n, 3) through ``view_proj`` (4, 4) on a ``size`` square image."""
    h = np.c_[points, np.ones(len(points))] @ view_proj.T
    w = np.where(np.abs(h[:, 3]) > 1e-12, h[:, 3], 1e-12)
    return (h[:, :2] / w[:, None] * 0.5 + 0.5) * size


def reprojection_error(points: np.ndarray, bake_eye: np.ndarray, plane_point: np.ndarray, plane_normal: np.ndarray,
                       view_proj: np.ndarray, size: int) -> float:
    """Mean screen distance (pixels) between visible ``points`` and their impostor images.

    Each point is drawn where the bake eye's ray through it meets the plane;
    the distance is measured on the image of ``view_proj`` (another camera).
    """
    on_plane = cast_onto_plane(bake_eye, points, plane_point, plane_normal)
    return float(np.linalg.norm(project(on_plane, view_proj, size) - project(points, view_proj, size), axis=1).mean())
