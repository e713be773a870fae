"""The crowd's rendering resources: its templates and the render settings."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from engine.errors import InvalidValueError
from engine.impostor.database import ImpostorDatabase
from engine.render.atlas_formats import AUTO, atlas_format
from engine.render.templates import TemplateMember, check_compatible, enclosing_sphere, merge_databases


@dataclass
class CrowdTemplate:
    """The crowd's templates (one or more, engine/render/templates.py) and the palette table (P, regions, 3).

    ``db`` is every member's database merged (templates as blocks of ``keyframes`` keyframes); ``sphere`` the
    bounding sphere around all of them; an agent's ``template`` column picks its member."""

    members: tuple[TemplateMember, ...]
    palettes: np.ndarray
    db: ImpostorDatabase = field(init=False)

    def __post_init__(self) -> None:
        self.members = tuple(self.members)
        check_compatible(self.members)
        self.db = merge_databases([m.db for m in self.members])

    @property
    def keyframes(self) -> int:
        """Keyframes of each template (the merged database holds ``len(members)`` times as many)."""
        return self.members[0].db.keyframes

    @property
    def mesh_levels(self) -> int:
        """Meshes in each template's polygon LOD chain."""
        return len(self.members[0].meshes)

    @property
    def weights(self) -> np.ndarray:
        return np.array([m.weight for m in self.members], np.float64)

    @property
    def spheres(self) -> np.ndarray:
        """(T, 2) float32 per template: its bounding sphere's centre height above the feet and radius, m."""
        return np.array([[m.db.centre[1], m.db.radius] for m in self.members], np.float32)

    @property
    def sphere(self) -> tuple[float, float]:
        """Bounding sphere of every template (height of the centre above the feet, radius), m."""
        return enclosing_sphere(np.array([m.db.centre for m in self.members]),
                                np.array([m.db.radius for m in self.members]))


DISTANCE_GROUPS = (120.0, 60.0, 30.0)  # m: lod_distances that thin the azimuths of far agents (32/16/8/4 views)
# to cut their texture working set, at 1.6 dB from the orbit (benchmarks.texture_groups); not the default


INSTANCE_ORDERS = ("page", "state", "agent")


@dataclass
class RenderSettings:
    """activation : m, nearer agents are polygons; lod_distances : m, beyond each one fewer azimuth group is
    used (one per group after the first; empty, the default: every group at every distance, see
    DISTANCE_GROUPS); per_pixel_depth : move impostor depth by the baked depth; blend : blended mode (the
    layout's neighbouring samples, weighted by angle) instead of the nearest sample; antialias : impostor
    pixels take the nearest sample's coverage of the whole pixel (8 taps, blended over the frame) instead of
    one alpha-tested point; texture_levels : how many pre-filtered half-resolution levels far impostors may
    use (engine/impostor/lod.py); atlas_format : how the pages are stored on the GPU (atlas_formats.py; changed
    at run time, the pages reload once); instance_order : the impostors' draw order."""

    activation: float = 12.0
    lod_distances: tuple[float, ...] = ()
    per_pixel_depth: bool = True
    blend: bool = False
    impostors: bool = True
    polygons: bool = True
    group_rule: str = "distance"  # azimuth texture groups by "distance" (lod_distances) or by "elevation" (thesis)
    mesh_distances: tuple[float, ...] = (20.0, 40.0, 80.0)  # m: polygons beyond each use the next mesh of the chain
    antialias: bool = True  # +5.1 dB / +0.12 SSIM from the orbit for 1.16x the frame (README, Measured)
    texture_levels: int = 1  # pre-filtered half-resolution levels far impostors may use (0: full resolution only);
    # one: the antialiased orbit frame as accurate as at level 0 and faster; more: faster still, less accurate
    atlas_format: str = "auto"  # how the pages are stored on the GPU: rgba8, bc2, bc3, bc7, or auto (rgba8 while it
    # fits one texture array of atlas_formats.BUDGET_BYTES, else bc2; atlas_formats.py)
    instance_order: str = "page"  # impostor draw order: "page" (by atlas page), "state" (template, keyframe, view,
    # level: the thesis' sort) or "agent" (unsorted); benchmarks.templates times them

    def __post_init__(self) -> None:
        if not (math.isfinite(self.activation) and self.activation >= 0):
            raise InvalidValueError(f"activation distance must be finite and >= 0, got {self.activation}")
        if self.atlas_format != AUTO:
            atlas_format(self.atlas_format)  # a clear error for an unknown one
        if self.instance_order not in INSTANCE_ORDERS:
            raise InvalidValueError(f"instance_order must be one of {list(INSTANCE_ORDERS)}, got {self.instance_order!r}")
        if self.group_rule not in ("distance", "elevation"):
            raise InvalidValueError(f"group_rule must be 'distance' or 'elevation', got {self.group_rule!r}")
        if not (isinstance(self.texture_levels, int) and 0 <= self.texture_levels <= 3):
            raise InvalidValueError(f"texture_levels must be 0..3, got {self.texture_levels!r}")
        if any(not (math.isfinite(d) and d > 0) for d in (*self.lod_distances, *self.mesh_distances)):
            raise InvalidValueError(f"lod distances must be positive, got {self.lod_distances}")

    def mesh_d2(self, meshes: int) -> np.ndarray:
        """Squared distances (increasing) beyond which the next of ``meshes`` polygon meshes is used."""
        d = np.sort(np.asarray(self.mesh_distances, np.float64))[: max(meshes - 1, 0)]
        return d ** 2

    def lod_d2(self, levels: int) -> np.ndarray:
        """Squared distances (increasing) beyond which one more azimuth group is dropped, for a layout of ``levels``;
        for the elevation rule only the length counts: a high view may drop every group but the first."""
        if self.group_rule == "elevation":
            return np.full(max(levels - 1, 0), np.inf)
        thresholds = np.sort(np.asarray(self.lod_distances, np.float64))
        return thresholds[len(thresholds) - min(levels - 1, len(thresholds)):] ** 2
