"""Impostor selection, per view: which agents are drawn, as polygons or as which impostor sample.

For every view in :class:`~engine.render.frame.Views` (numba, in
parallel): frustum culling of the template's bounding sphere; agents
nearer than the activation distance become polygons (their keyframe from
the animation clock); the others take the eye direction in their own
frame (agents only turn about +Y; an orthographic view has one direction
for all), the number of LOD distances they are beyond, and the view
layout's sample for both; an agent's ``template`` column picks its block of
keyframes (engine/render/templates.py). Visible agents' rows are then
grouped by atlas page (impostors) and (mesh level, template, keyframe)
(polygons) in the view's DrawList;
:class:`GatherInstances` turns them into instance rows.
"""

from __future__ import annotations

import math

import numpy as np

from engine.render.crowd import CrowdTemplate, RenderSettings
from engine.render.frame import View, Views
from engine.render.instances import SELECTION_LOD, SELECTION_ROW, SELECTION_SAMPLE, InstanceLayout
from engine.system import Phase, System
from systems.impostor_select.kernels import CULLED, IMPOSTOR, OCCLUDED, Eye, SelectRules, classify, group, order_by_state


class ImpostorSelect(System):
    """Cull the crowd, split polygons from impostors and pick samples, for every view."""

    phase = Phase.VISIBILITY
    reads = ("position", "heading", "anim_phase", "template")
    needs = (CrowdTemplate, RenderSettings)
    needs_mut = (Views,)

    def setup(self, world) -> None:
        self._local = np.zeros((0, 3), np.float32)
        self._far = np.zeros(0, np.int8)
        self._view = np.zeros(0, np.int32)

    def run(self, dt: float) -> None:
        n = self.world.agents.count
        if self._far.size < n:
            capacity = self.world.agents.capacity
            self._local = np.zeros((capacity, 3), np.float32)
            self._far = np.zeros(capacity, np.int8)
            self._view = np.zeros(capacity, np.int32)
        for view in self.world.resource(Views):
            if view.target is None:  # a view switched off (a shadow cascade with nothing to receive)
                view.draw.n_impostors = view.draw.n_polygons = 0
                continue
            self.select(view)

    def select(self, view: View) -> None:
        """Fill ``view.draw`` with this frame's selection for ``view``."""
        agents, template = self.world.agents, self.world.resource(CrowdTemplate)
        settings, db = self.world.resource(RenderSettings), template.db
        n, out, camera, layout = agents.count, view.draw, view.camera, db.layout
        if out.kind.size < n:
            capacity = agents.capacity
            out.kind, out.choice = np.zeros(capacity, np.int8), np.zeros(capacity, np.int32)
            out.lod = np.zeros(capacity, np.int32)
            out.impostor_rows, out.polygon_rows = np.zeros(capacity, np.int32), np.zeros(capacity, np.int32)
        kind, choice = out.kind[:n], out.choice[:n]
        local, far, samples = self._local[:n], self._far[:n], self._view[:n]
        centre_y, radius = template.sphere
        activation = settings.activation if settings.polygons and view.polygons else 0.0
        eye = camera.eye.astype(np.float64)
        towards = -camera.direction() if camera.orthographic else np.zeros(3)
        height_px = view.target.height if view.target else camera.height
        ratios = np.array([texel_ratios(m.db, camera, height_px) for m in template.members], np.float64)
        texel_ratio, ortho_ratio = np.ascontiguousarray(ratios[:, 0]), np.ascontiguousarray(ratios[:, 1])
        rules = SelectRules(float(centre_y), float(radius), float(activation), settings.lod_d2(layout.lod_levels),
                            settings.mesh_d2(template.mesh_levels), int(template.keyframes), len(template.members),
                            texel_ratio, ortho_ratio, int(settings.texture_levels),
                            float(layout.elevation_ring_step()) if settings.group_rule == "elevation" else 0.0)
        classify(agents["position"], agents["heading"], agents["anim_phase"], agents["template"],
                 out.hidden[:n] if out.hidden.size >= n else out.hidden[:0],
                 Eye(eye, np.asarray(towards, np.float64), camera.frustum_planes_rel()), rules, kind, choice, local, far,
                 out.lod[:n])
        out.frustum_culled = int(np.count_nonzero(kind == CULLED))  # before group() culls empty records
        layout.encode_far(local, far, kind == IMPOSTOR, samples)
        pages = len(db.albedo_pages)
        out.page_starts = np.zeros(pages + 1, np.int64)
        out.frame_starts = np.zeros(template.mesh_levels * db.keyframes + 1, np.int64)
        m_imp, m_poly = group(kind, choice, samples, layout.count, db.page, pages, db.keyframes, out.impostor_rows,
                              out.polygon_rows, out.page_starts, out.frame_starts, out.lod[:n])
        order_instances(settings.instance_order, out.impostor_rows[:m_imp], choice, out.lod[:n],
                        settings.texture_levels + 1, db.count)
        out.eye, out.n_impostors, out.n_polygons = eye, int(m_imp), int(m_poly)
        out.culled = int(n - m_imp - m_poly)
        out.occluded = int(np.count_nonzero(kind == OCCLUDED))


def order_instances(order: str, rows: np.ndarray, records: np.ndarray, level: np.ndarray, levels: int,
                    count: int) -> None:
    """Reorder the impostor ``rows`` (m,) in place: "page" leaves group()'s order (by atlas page, agents in row
    order within a page), "state" sorts them by (record, texture level) (template, keyframe, view, level: the
    thesis' order), "agent" by agent row (unsorted draws). ``page_starts`` slices the rows only in "page" order."""
    if order == "page" or len(rows) < 2:
        return
    if order == "agent":
        rows.sort()
        return
    out = np.empty_like(rows)
    order_by_state(rows, records, level, levels, count, out)
    rows[:] = out


def texel_ratios(db, camera, height_px: int) -> tuple[float, float]:
    """Bake texels per screen pixel: per metre of distance (perspective), and flat (orthographic).

    The bake image of ``image_size`` pixels spans the template's sphere at the
    bake distance D: 2 D tan(asin(R / D)) metres.
    """
    distance, radius = float(db.params["distance"]), float(db.radius)
    span = 2.0 * distance * math.tan(math.asin(min(radius / distance, 0.999)))
    bake_px_per_m = float(db.params["image_size"]) / span
    if camera.orthographic:
        return 0.0, bake_px_per_m * 2.0 * camera.half_height / height_px
    focal_px = height_px / (2.0 * math.tan(camera.fovy / 2.0))
    return bake_px_per_m / focal_px, 0.0


class GatherInstances(System):
    """Per view, the selected agents' instance rows, attribute by attribute from the declared instance layout."""

    phase = Phase.VISIBILITY
    after = (ImpostorSelect,)
    reads = ("position", "heading", "palette")
    needs = (InstanceLayout,)
    needs_mut = (Views,)

    def setup(self, world) -> None:
        self._rows = np.zeros(0, np.int32)

    def run(self, dt: float) -> None:
        agents, layout = self.world.agents, self.world.resource(InstanceLayout)
        if self._rows.size < agents.count:
            self._rows = np.arange(agents.capacity, dtype=np.int32)
        for view in self.world.resource(Views):
            draw = view.draw
            if draw.impostors.shape != (agents.capacity, layout.floats):
                draw.impostors, draw.polygons = layout.empty(agents.capacity), layout.empty(agents.capacity)
            picked = {SELECTION_SAMPLE: draw.choice[: agents.count], SELECTION_LOD: draw.lod[: agents.count],
                      SELECTION_ROW: self._rows[: agents.count]}
            layout.gather(agents, draw.impostor_rows[: draw.n_impostors], picked, draw.eye, draw.impostors)
            layout.gather(agents, draw.polygon_rows[: draw.n_polygons], picked, draw.eye, draw.polygons)
