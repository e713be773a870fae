"""Where the impostor quad sits: the three planes of the thesis, and their error.

For one sample the baker knows the visible surface points (pixels
re-projected with the depth buffer). The quad lies on a plane:

- ``origin``: orthogonal to the sampling direction, through the template's
  geometric centre (the thesis' first choice; the centre of the bounding box
  over all keyframes, not the feet);
- ``displaced`` (default, the thesis' winner): orthogonal to the sampling
  direction, through the centroid depth of the visible points;
- ``pca``: least-squares plane of the visible points (the smallest principal
  axis as normal, oriented towards the eye), its tilt from the sampling
  direction capped at ``MAX_PCA_TILT_DEG`` (a plane near edge-on to the bake
  eye casts the crop to near infinity: uncapped, the walker's horizon and pole
  views came out tilted by more than 80 degrees).

The quad is the crop rectangle of the visible pixels cast from the bake eye
onto the plane (the smallest rectangle enclosing the projection of all
visible points). On a tilted (PCA) plane the image-to-quad mapping is
projective, not affine: the renderers interpolate (u z, v z, z), z the depth
of each corner from the bake eye, and divide (:func:`corner_depths`). Its reprojection error is how far, on the screen of
another camera, each visible point appears from where it truly is.
"""

from __future__ import annotations

import numpy as np

from engine.errors import InvalidValueError

PLANES = ("displaced", "origin", "pca")
MAX_PCA_TILT_DEG = 60.0


def fit_plane(points: np.ndarray, towards_eye: np.ndarray, kind: str = "displaced",
              centre: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Plane (point (3,), unit normal (3,)) for visible ``points`` (n, 3), n >= 1.

    towards_eye : (3,) unit sampling direction; the normal faces it.
    centre : (3,) the template's geometric centre (the origin plane passes through it).
    """
    v = np.asarray(towards_eye, dtype=np.float64)
    if kind == "origin":
        c = np.zeros(3) if centre is None else np.asarray(centre, np.float64)
        return (c @ v) * v, v
    if kind == "displaced":
        centroid_depth = float(np.mean(points @ v))
        return centroid_depth * v, v
    if kind == "pca":
        centroid = points.mean(axis=0)
        if len(points) < 3:
            return centroid, v
        _, vectors = np.linalg.eigh(np.cov((points - centroid).T))
        normal = vectors[:, 0] if vectors[:, 0] @ v >= 0 else -vectors[:, 0]
        return centroid, _capped_tilt(normal, v, np.radians(MAX_PCA_TILT_DEG))
    raise InvalidValueError(f"unknown impostor plane {kind!r}; choose one of {PLANES}")


def _capped_tilt(normal: np.ndarray, v: np.ndarray, limit: float) -> np.ndarray:
    """``normal`` turned towards ``v`` until the angle between them is at most ``limit`` (radians)."""
    cos = float(np.clip(normal @ v, -1.0, 1.0))
    if cos >= np.cos(limit):
        return normal
    side = normal - cos * v
    length = np.linalg.norm(side)
    if length < 1e-12:
        return v
    return np.cos(limit) * v + np.sin(limit) * side / length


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


def corner_depths(corners: np.ndarray, directions: np.ndarray, centre: np.ndarray, distance: float) -> np.ndarray:
    """Depth (N, 4) of each quad corner from its bake eye along the sampling direction, over ``distance``.

    corners (N, 4, 3), directions (N, 3) unit sampling directions, centre
    (3,); the bake eye is ``centre + distance * direction``. 1 for a corner
    in the plane through the centre; equal on a quad orthogonal to the
    direction (then the mapping is affine).
    """
    offset = np.einsum("nkc,nc->nk", np.asarray(corners, np.float64) - np.asarray(centre, np.float64), directions)
    return ((distance - offset) / distance).astype(np.float32)
