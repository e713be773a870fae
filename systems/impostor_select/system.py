"""Impostor selection: which agents are drawn, as polygons or as which impostor sample.

Per agent (numba, in parallel): frustum culling of the template's bounding
sphere; agents nearer than the activation distance become polygons (their
keyframe from the animation clock); the others take the eye direction in
their own frame (agents only turn about +Y), the azimuth texture group
their distance allows, and the layout's sample for it. Visible agents are
then packed, camera-relative, into instance rows grouped by atlas page
(impostors) and keyframe (polygons), ready for one upload each.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from engine.character.model import CharacterModel
from engine.errors import InvalidValueError
from engine.impostor.database import ImpostorDatabase
from engine.render.view import Camera
from engine.system import Phase, System
from systems.impostor_select.kernels import compact, select


@dataclass
class CrowdTemplate:
    """The crowd's template: polygon model, its impostor database, and the palette table (P, regions, 3)."""

    model: CharacterModel
    db: ImpostorDatabase
    palettes: np.ndarray

    @property
    def sphere(self) -> tuple[float, float]:
        """Bounding sphere (height of the centre above the feet, radius), m."""
        return float(self.db.centre[1]), float(self.db.radius) + float(np.abs(self.db.centre[[0, 2]]).max())


@dataclass
class RenderSettings:
    """activation : m, nearer agents are polygons; lod_distances : m, beyond each one fewer azimuth group is
    used (one per group after the first); per_pixel_depth : move impostor depth by the baked depth; blend :
    blended mode (4 neighbouring samples weighted by angle) instead of the nearest sample."""

    activation: float = 12.0
    lod_distances: tuple[float, ...] = (120.0, 60.0, 30.0)
    per_pixel_depth: bool = True
    blend: bool = False
    impostors: bool = True
    polygons: bool = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.activation) and self.activation >= 0):
            raise InvalidValueError(f"activation distance must be finite and >= 0, got {self.activation}")
        if any(not (math.isfinite(d) and d > 0) for d in self.lod_distances):
            raise InvalidValueError(f"lod distances must be positive, got {self.lod_distances}")


@dataclass
class DrawList:
    """This frame's instance rows (8 float32 each) and how they are grouped."""

    impostors: np.ndarray = field(default_factory=lambda: np.zeros((0, 8), np.float32))
    polygons: np.ndarray = field(default_factory=lambda: np.zeros((0, 8), np.float32))
    page_starts: np.ndarray = field(default_factory=lambda: np.zeros(1, np.int64))
    frame_starts: np.ndarray = field(default_factory=lambda: np.zeros(1, np.int64))
    eye: np.ndarray = field(default_factory=lambda: np.zeros(3))
    n_impostors: int = 0
    n_polygons: int = 0
    culled: int = 0


class ImpostorSelect(System):
    """Cull the crowd, split polygons from impostors, pick samples, pack instances."""

    phase = Phase.VISIBILITY
    reads = ("position", "heading", "anim_phase", "palette")
    needs = (Camera, CrowdTemplate, RenderSettings, DrawList)

    def setup(self, world) -> None:
        self._kind = np.zeros(0, np.int8)
        self._choice = np.zeros(0, np.int32)

    def run(self, dt: float) -> None:
        agents, camera = self.world.agents, self.world.resource(Camera)
        template, settings = self.world.resource(CrowdTemplate), self.world.resource(RenderSettings)
        out, db = self.world.resource(DrawList), template.db
        n = agents.count
        if self._kind.size < n:
            self._kind = np.zeros(agents.capacity, np.int8)
            self._choice = np.zeros(agents.capacity, np.int32)
            out.impostors = np.zeros((agents.capacity, 8), np.float32)
            out.polygons = np.zeros((agents.capacity, 8), np.float32)
        kind, choice = self._kind[:n], self._choice[:n]
        layout = db.layout
        levels = layout.lod_levels  # the farthest levels - 1 thresholds, squared and increasing
        thresholds = np.sort(np.asarray(settings.lod_distances, np.float64))
        lod = thresholds[len(thresholds) - min(levels - 1, len(thresholds)):] ** 2
        centre_y, radius = template.sphere
        activation = settings.activation if settings.polygons else 0.0
        eye = camera.eye.astype(np.float64)
        select(agents["position"], agents["heading"], agents["anim_phase"], eye, camera.frustum_planes_rel(),
               centre_y, radius, activation, lod, 0 if layout.kind == "latlong" else 1,
               getattr(layout, "azimuths", 1), getattr(layout, "elevations", 2), getattr(layout, "n", 1),
               db.keyframes, layout.count, db.page, kind, choice)
        pages = len(db.albedo_pages)
        page_starts, frame_starts = np.zeros(pages + 1, np.int64), np.zeros(db.keyframes + 1, np.int64)
        m_imp, m_poly = compact(kind, choice, agents["position"], agents["heading"], agents["palette"], eye, db.page,
                                pages, db.keyframes, out.impostors, out.polygons, page_starts, frame_starts)
        out.page_starts, out.frame_starts, out.eye = page_starts, frame_starts, eye
        out.n_impostors, out.n_polygons = int(m_imp), int(m_poly)
        out.culled = int(n - m_imp - m_poly)
