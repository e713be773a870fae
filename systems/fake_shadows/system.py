"""Fake ground shadows (the thesis' crowd on flat ground): each agent's sample seen from the sun, laid on the ground.

FakeShadowSelect (VISIBILITY, after the instance gather) takes, in every
view that draws the FakeShadowPass, the agents drawn there (impostors and
polygons) and those the occlusion culler hid (a shadow can fall where its
caster cannot be seen) whose feet are in sunlight (ShadowCoverage's line below 2 cm over
the feet), picks for each the impostor record of its keyframe seen from the
sun (the view layout's encoder on the sun's direction in the agent's
frame: the same rule as the selection for an eye), and gathers their
instance rows. The FakeShadowPass (DRAW, after the city, before the crowd)
draws them in one instanced call (engine/render/fake_shadow_gpu.py): the
record's quad projected along the sun onto the plane of the feet, dark and
translucent where the record's silhouette is. Nothing is drawn with the sun
at or below the horizon.
"""

from __future__ import annotations

import numpy as np

from components.shadows import SHADOW
from engine.errors import InvalidValueError
from engine.render.crowd import CrowdTemplate
from engine.render.fake_shadow_gpu import FakeShadowGPU
from engine.render.frame import View, Views
from engine.render.instances import SELECTION_LOD, SELECTION_SAMPLE, InstanceLayout
from engine.render.lighting import Sunlight
from engine.render.shadow_gpu import ShadowSettings
from engine.system import Phase, System
from systems.fake_shadows.kernels import sun_in_agent_frame
from systems.impostor_select import GatherInstances
from systems.impostor_select.kernels import OCCLUDED
from systems.render_passes import CityPass, RenderPass

FEET_LIT = 0.02  # m: agents whose shadow line is below this over the feet cast a fake shadow


def sun_records(world, rows: np.ndarray, sun: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rows kept, their records): for agent ``rows``, the record of each one's keyframe seen from ``sun``."""
    agents, template = world.agents, world.resource(CrowdTemplate)
    db = template.db
    rows = np.ascontiguousarray(rows, np.int32)
    if len(rows) and (rows.min() < 0 or rows.max() >= agents.count):
        raise InvalidValueError(f"fake shadow rows outside the live agents 0..{agents.count - 1}")
    m = len(rows)
    local, keyframe = np.zeros((m, 3), np.float32), np.zeros(m, np.int32)
    sun_in_agent_frame(rows, agents["heading"], agents["anim_phase"], np.asarray(sun, np.float64),
                       template.keyframes, local, keyframe)
    keyframe += np.clip(agents["template"][rows], 0, len(template.members) - 1) * template.keyframes
    views = np.zeros(m, np.int32)
    db.layout.encode_far(local, np.zeros(m, np.int8), np.ones(m, bool), views)
    records = keyframe * db.layout.count + views
    kept = db.page[records] >= 0
    return rows[kept], records[kept]


class FakeShadowSelect(System):
    """The fake shadows' instance rows of every view that draws them (see the module docstring)."""

    phase = Phase.VISIBILITY
    after = (GatherInstances,)
    reads = ("position", "heading", "anim_phase", "palette", "template", SHADOW.name)
    needs = (CrowdTemplate, InstanceLayout, Sunlight, ShadowSettings, Views)
    needs_mut = (FakeShadowGPU,)

    def run(self, dt: float) -> None:
        world, agents = self.world, self.world.agents
        gpu, layout = world.resource(FakeShadowGPU), world.resource(InstanceLayout)
        sun = world.resource(Sunlight).direction
        gpu.rows.clear()
        if agents.count == 0 or sun[1] <= 0.0 or not world.resource(ShadowSettings).enabled:
            return
        if gpu.records.size < agents.capacity:
            gpu.records = np.zeros(agents.capacity, np.int32)
            gpu.levels = np.zeros(agents.capacity, np.int32)  # fake shadows read level 0
        picked = {SELECTION_SAMPLE: gpu.records[: agents.count], SELECTION_LOD: gpu.levels[: agents.count]}
        line = agents["shadow"][:, 1]
        for view in world.resource(Views):
            if not view.draws(FakeShadowPass.label()):
                continue
            d = view.draw
            # occlusion-culled agents too: an agent hidden behind a wall may cast its shadow into the street
            hidden = (np.flatnonzero(d.kind[: agents.count] == OCCLUDED).astype(np.int32) if d.occluded
                      else np.zeros(0, np.int32))
            drawn = np.concatenate([d.impostor_rows[: d.n_impostors], d.polygon_rows[: d.n_polygons], hidden])
            rows, records = sun_records(world, drawn[line[drawn] < FEET_LIT], sun)
            gpu.records[rows] = records
            out = gpu.instances.get(view.name)
            if out is None or out.shape != (agents.capacity, layout.floats):
                out = gpu.instances[view.name] = layout.empty(agents.capacity)
            layout.gather(agents, rows, picked, d.eye, out)
            gpu.rows[view.name] = out[: len(rows)]


class FakeShadowPass(RenderPass):
    """The fake ground shadows, one instanced draw per view (after the city, before the crowd)."""

    after = (CityPass,)
    before = ("PolygonPass", "ImpostorPass")
    needs = (Views, FakeShadowGPU, Sunlight, ShadowSettings)

    def draw(self, view: View) -> None:
        gpu = self.world.resource(FakeShadowGPU)
        rows = gpu.rows.get(view.name)
        if rows is not None and len(rows):
            gpu.draw(rows, view, self.world.resource(Sunlight), self.world.resource(ShadowSettings).fake_strength)
