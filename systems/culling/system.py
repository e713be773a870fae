"""Occlusion culling of the crowd, per perspective view, before the selection (VISIBILITY).

Two methods, chosen by :class:`CullingSettings.method`:

- ``"2.5d"``: the thesis' structure, the kd-tree over the city's tiles
  (engine/city/occluders.py) walked front to back from the eye while an
  occlusion horizon of the visible occluders grows (kernels.py);
- ``"hiz"``: the buildings' depth from the view, read back and reduced into
  a max-depth pyramid, each agent's sphere tested against it (hiz.py);
- ``"none"``: frustum culling only (inside the selection).

Each agent is bounded by its template's sphere grown by ``reach`` template
radii (an impostor's per-pixel depth moves its fragments by up to one
radius), as an upright cylinder for the 2.5D method. The result is the
view's ``draw.hidden`` flags, which the selection turns into OCCLUDED
agents; ``draw.occluded``, ``draw.frustum_culled`` and ``draw.culling_ms``
are the counts and the time. Orthographic views (the sun's cascades, maps)
are not occlusion culled: an agent hidden from the camera may still cast a
visible shadow.

Defined behaviour: with the eye inside a footprint prism, that footprint
occludes nothing (its walls are seen from inside, and the near plane may
open them); in a mesh city with the eye below the geometry heightmap, the
frame is not occlusion culled. Occluders nearer than the near plane's
corners are left out. With ``adaptive`` on, a view whose eye is above the
tallest building and whose last probe hid less than ``min_gain`` of the
agents in its frustum skips the culler for the next ``probe_every - 1``
frames (a high camera, where occlusion is near zero, does not pay for
it; among the buildings it never skips); tests and the benchmark turn it
off.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from engine.city.heightmap import Heightmap
from engine.city.model import City
from engine.city.occluders import OccluderTree, build_occluder_tree
from engine.errors import InvalidValueError
from engine.render.crowd import CrowdTemplate
from engine.render.frame import View, Views
from engine.render.scene_gpu import SceneGPU
from engine.system import Phase, System
from systems.culling import kernels
from systems.culling.hiz import HiZ
from systems.impostor_select import ImpostorSelect

METHODS = ("none", "2.5d", "hiz")
STEPS = 8  # claims kept per horizon bin


@dataclass
class CullingSettings:
    """method : one of METHODS; bins : azimuth bins of the horizon (a multiple of 32); reach : template radii
    added to the sphere for per-pixel depth; adaptive, probe_every, min_gain : see the module docstring."""

    method: str = "2.5d"
    bins: int = 4096
    reach: float = 1.0
    adaptive: bool = True
    probe_every: int = 16
    min_gain: float = 0.02

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise InvalidValueError(f"culling method must be one of {METHODS}, got {self.method!r}")
        if not (self.bins >= kernels.BLOCK and self.bins % kernels.BLOCK == 0):
            raise InvalidValueError(f"horizon bins must be a positive multiple of {kernels.BLOCK}, got {self.bins}")
        if not (math.isfinite(self.reach) and self.reach >= 0):
            raise InvalidValueError(f"culling reach must be >= 0 template radii, got {self.reach}")
        if self.probe_every < 1 or not (0 <= self.min_gain <= 1):
            raise InvalidValueError("probe_every must be >= 1 and min_gain within 0..1")


@dataclass
class CullingStats:
    """Last frame's work per view name: leaves visited and occluders added (2.5D), whether the view skipped."""

    visited: dict[str, int] = field(default_factory=dict)
    occluders: dict[str, int] = field(default_factory=dict)
    skipped: dict[str, bool] = field(default_factory=dict)


def near_reach(camera) -> float:
    """Plan distance from the eye to the near plane's corners, m: occluders nearer may be cut open."""
    ty = math.tan(camera.fovy / 2.0)
    return camera.near * math.sqrt(1.0 + ty * ty * (1.0 + camera.aspect ** 2))


class Horizon:
    """Scratch of the 2.5D culler (the horizon's bins, the leaves' marks), sized once per tree and bin count and
    grown with the crowd; ``steps``: the claims each bin keeps (kernels.py)."""

    def __init__(self, tree: OccluderTree, bins: int, steps: int = STEPS) -> None:
        self.tree, self.bins = tree, bins
        self.arrays = kernels.HorizonBins(np.zeros((bins, steps)), np.zeros((bins, steps)), np.zeros(bins, np.int64),
                                          np.zeros((bins, 6)), np.zeros(bins // kernels.BLOCK),
                                          np.zeros(bins // kernels.BLOCK))
        self.leaf_mark = np.full(tree.nodes, -1, np.int64)
        self.leaf_of, self.present = np.zeros(0, np.int32), np.zeros(tree.nodes, np.uint8)
        self.excluded = np.zeros(max(len(tree.footprints), 1), np.bool_)
        self.frame = 0

    def cull(self, position: np.ndarray, camera, top_offset: float, radius: float, excluded: list[int],
             hidden: np.ndarray) -> tuple[int, int]:
        n = len(position)
        if self.leaf_of.size < n:
            self.leaf_of = np.zeros(2 * n, np.int32)
        self.excluded[:] = False
        self.excluded[excluded] = True
        self.frame += 1
        return kernels.occlusion_cull(position, float(top_offset), float(radius),
                                      np.asarray(camera.eye, np.float64), camera.frustum_planes_rel(),
                                      near_reach(camera), self.excluded, self.tree, self.arrays, hidden,
                                      self.leaf_mark, self.frame, self.leaf_of[:n], self.present)


class OcclusionCulling(System):
    """Flag the agents each perspective view cannot see past the city (see the module docstring)."""

    phase = Phase.VISIBILITY
    before = (ImpostorSelect,)
    reads = ("position",)
    needs = (CrowdTemplate, CullingSettings, OccluderTree, SceneGPU)
    needs_mut = (Views, CullingStats)

    def setup(self, world) -> None:
        self._horizon: Horizon | None = None
        self._hiz: dict[str, HiZ] = {}
        self._skip: dict[str, int] = {}

    def run(self, dt: float) -> None:
        settings = self.world.resource(CullingSettings)
        stats = self.world.resource(CullingStats)
        for view in self.world.resource(Views):
            d = view.draw
            d.culling_ms = 0.0
            if view.target is None or view.camera.orthographic or settings.method == "none":
                d.hidden = d.hidden[:0]
                continue
            if view.camera.eye[1] <= self.tallest():
                self._skip[view.name] = 0  # back among the buildings: cull from this frame on
            if settings.adaptive and self._skip.get(view.name, 0) > 0:
                self._skip[view.name] -= 1
                d.hidden, stats.skipped[view.name] = d.hidden[:0], True
                continue
            stats.skipped[view.name] = False
            start = time.perf_counter()
            self.cull(view, settings, stats)
            d.culling_ms = 1000.0 * (time.perf_counter() - start)

    def tallest(self) -> float:
        """The highest geometry of the city, m."""
        tree = self.world.resource(OccluderTree)
        return float(tree.top[0]) if tree.nodes else 0.0

    def after_selection(self, view: View, settings: CullingSettings) -> None:
        """Called by :class:`CullingGain` once the selection has counted: start skipping where it hid little."""
        d = view.draw
        if not settings.adaptive or d.hidden.size == 0:
            return
        if view.camera.eye[1] <= self.tallest():
            return  # among the buildings a turn of the head changes everything: never skip
        in_frustum = d.occluded + d.n_impostors + d.n_polygons
        if in_frustum == 0 or d.occluded < settings.min_gain * in_frustum:
            self._skip[view.name] = settings.probe_every - 1

    def cull(self, view: View, settings: CullingSettings, stats: CullingStats) -> None:
        world, agents = self.world, self.world.agents
        n, d = agents.count, view.draw
        if d.hidden.size < agents.capacity:
            d.hidden = np.zeros(agents.capacity, np.uint8)
        hidden = d.hidden[:n]
        hidden[:] = 0
        if n == 0:
            return
        centre_y, radius = world.resource(CrowdTemplate).sphere
        grown = radius * (1.0 + settings.reach)
        camera = view.camera
        if settings.method == "hiz":
            hiz = self._hiz.get(view.name)
            if hiz is None or hiz.size != (view.target.width, view.target.height):
                hiz = self._hiz[view.name] = HiZ(world.resource(SceneGPU), view.target.width, view.target.height)
            hiz.cull(camera, agents["position"], centre_y, grown, hidden)
            return
        tree = world.resource(OccluderTree)
        if self._horizon is None or self._horizon.tree is not tree or self._horizon.bins != settings.bins:
            self._horizon = Horizon(tree, settings.bins)
        eye = camera.eye
        excluded = tree.owners_holding(eye)
        if not tree.footprints and world.has(Heightmap):  # a mesh city: the eye inside the geometry culls nothing
            h = float(world.resource(Heightmap).sample(np.array([eye[0]]), np.array([eye[2]]))[0])
            if math.isfinite(h) and eye[1] < h:
                return
        visited, added = self._horizon.cull(agents["position"], camera, centre_y + grown, grown, excluded, hidden)
        stats.visited[view.name], stats.occluders[view.name] = int(visited), int(added)


class CullingGain(System):
    """After the selection: let the culler decide from the counts whether to skip the next frames."""

    phase = Phase.VISIBILITY
    after = (ImpostorSelect,)
    needs = (CullingSettings, Views)

    def run(self, dt: float) -> None:
        culler = self.world.system(OcclusionCulling)
        settings = self.world.resource(CullingSettings)
        for view in self.world.resource(Views):
            if not view.camera.orthographic and view.target is not None:
                culler.after_selection(view, settings)


@dataclass
class CullingPlugin:
    """Occlusion culling: the occluder tree of the world's City (and Heightmap, for a mesh city), the settings,
    and the two systems."""

    settings: CullingSettings = field(default_factory=CullingSettings)

    def build(self, world) -> None:
        if not world.has(City):
            raise InvalidValueError("occlusion culling needs a City resource (add the navigation plugin first)")
        hm = world.resource(Heightmap) if world.has(Heightmap) else None
        world.insert(build_occluder_tree(world.resource(City), hm))
        world.insert(self.settings)
        world.insert(CullingStats())
        world.add_chain(OcclusionCulling(), CullingGain())
