"""The shadow plugin: the sun's shadows in the four cases of METHOD.md section 6, in one of four modes.

``ShadowPlugin(mode).build(world)`` (after the navigation plugin, for the
geometry heightmap, and after the render and lighting plugins):

- ``thesis``: the shadow height map (ShadowHeights, ShadowCoverage: the
  buildings on the crowd, per agent as a sloping shadow line; the city's
  surfaces read the same map per fragment: the buildings on the ground) and
  the fake ground shadows (the crowd on flat ground);
- ``shadowmap``: shadow-map cascades of the sun's view (ShadowViews fits
  them, ShadowCasterPass draws the city and the crowd into them, depth
  only, the impostors alpha-tested at their baked depth and selected for the
  sun's view, so an agent hidden from the camera still casts); the city and
  the crowd read them with PCF (impostors at their per-pixel depth);
- ``hybrid``: the height map for the buildings on the crowd and on the
  ground, the cascades for the crowd's shadows on the city and on itself
  (the maps hold only the crowd), no fake shadows;
- ``none``: nothing is added.

The sun is the world's Sunlight (set its direction to move it: the height
map is rebuilt when it changes; engine/render/sun_position.py turns a time
and place into a direction).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from components.shadows import SHADOW
from engine.city.heightmap import Heightmap
from engine.city.model import City
from engine.errors import InvalidValueError
from engine.render.crowd import CrowdTemplate, RenderSettings
from engine.render.fake_shadow_gpu import FakeShadowGPU
from engine.render.frame import View, Views
from engine.render.instances import InstanceAttribute, InstanceLayout
from engine.render.lighting import Sunlight
from engine.render.scene_gpu import SceneGPU
from engine.render.shader_library import ShaderHooks
from engine.render.shadow_gpu import ShadowGPU, ShadowSettings, fit_cascades
from engine.system import Phase, System
from engine.world import World
from systems.fake_shadows import FakeShadowPass, FakeShadowSelect
from systems.impostor_select import ImpostorSelect
from systems.render_passes import ClearPass, CityPass, RenderPass
from systems.shadow_coverage import ShadowCoverage, ShadowHeights

SHADOW_ATTRIBUTE = InstanceAttribute("shadow", SHADOW.name, 4, "f",
                                     doc="covered fraction, shadow line over the feet, its slopes (x, z)")
CASTER_PASSES = ("ShadowCasterPass",)
SHADOW_SYSTEMS = ("ShadowHeights", "ShadowCoverage", "FakeShadowSelect", "ShadowViews")  # metrics' shadows_ms


def sun_view_name(k: int) -> str:
    return f"sun{k}"


def shadow_receivers(world, city: bool, sun: np.ndarray) -> np.ndarray | None:
    """World box (2, 3) of what receives: the crowd and a body's shadow around it (and the city), or None."""
    agents, template = world.agents, world.resource(CrowdTemplate)
    body = 2.0 * float(template.db.centre[1])
    boxes = []
    if agents.count:
        p = agents["position"]
        lo, hi = p.min(axis=0).astype(np.float64), p.max(axis=0).astype(np.float64)
        reach = float(template.db.radius) + min(body * np.hypot(sun[0], sun[2]) / max(sun[1], 1e-3), 50.0)
        boxes.append((lo - [reach, 0.0, reach], hi + [reach, body, reach]))
    if city and world.has(City):
        c = world.resource(City)
        boxes.append((np.array([c.bounds[0], 0.0, c.bounds[1]]),
                      np.array([c.bounds[2], float(c.heights.max(initial=0.0)), c.bounds[3]])))
    boxes = [(lo, hi) for lo, hi in boxes if np.isfinite(lo).all() and np.isfinite(hi).all()]
    if not boxes:
        return None
    return np.array([np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0)])


class ShadowViews(System):
    """Fit the sun's cascades to the main view's receivers every frame (engine/render/shadow_gpu.fit_cascades)."""

    phase = Phase.VISIBILITY
    before = (ImpostorSelect,)
    reads = ("position",)
    needs = (ShadowGPU, Sunlight, CrowdTemplate)
    needs_mut = (Views,)

    def run(self, dt: float) -> None:
        world = self.world
        gpu, views = world.resource(ShadowGPU), world.resource(Views)
        settings, sun = gpu.settings, world.resource(Sunlight).direction
        main = views.main
        receivers = shadow_receivers(world, settings.city_casts, sun)
        city_top = float(world.resource(City).heights.max(initial=0.0)) if world.has(City) else 0.0
        top = max(city_top if settings.city_casts else 0.0, receivers[1, 1] if receivers is not None else 0.0)
        fits = [(None, -1.0)] * settings.cascades
        if sun[1] > 0 and settings.enabled:
            fits = fit_cascades(main.camera, sun, receivers, top, settings.map_size, settings.cascades,
                                settings.split_lambda)
        for k, (cascade, (camera, split)) in enumerate(zip(gpu.cascades, fits)):
            cascade.camera, cascade.split = camera, split
            view = views[sun_view_name(k)]
            if camera is not None:
                view.camera = camera
            if camera is not None:  # the corner of the map it uses
                cascade.target.width = cascade.target.height = camera.height
            view.target = cascade.target if camera is not None else None  # off: neither selected for nor drawn


class ShadowCasterPass(RenderPass):
    """Depth of the casters into every live cascade: the city (shadowmap mode) and the crowd, sun-selected."""

    after = (ClearPass,)
    before = (CityPass,)
    needs = (Views, SceneGPU, Sunlight, RenderSettings, ShadowGPU)

    def run(self, dt: float) -> None:
        gpu = self.world.resource(ShadowGPU)
        views = self.world.resource(Views)
        for k, cascade in enumerate(gpu.cascades):
            view = views[sun_view_name(k)]
            if cascade.camera is not None and view.target is not None:
                view.target.use()
                cascade.framebuffer.clear(depth=1.0)
                self.draw(view)

    def draw(self, view: View) -> None:
        world = self.world
        scene, settings = world.resource(SceneGPU), world.resource(RenderSettings)
        sun = world.resource(Sunlight)  # its apply() switches every other light and the shadows off
        if world.resource(ShadowGPU).settings.city_casts and scene.city is not None:
            scene.city.draw_depth(view.camera)
        d = view.draw
        scene.crowd.draw_polygons(d.polygons[: d.n_polygons], d.frame_starts, view.camera, sun)
        scene.crowd.draw_impostors(d.impostors[: d.n_impostors], view.camera, sun, True, False,
                                   settings.texture_levels, depth_only=True)


@dataclass
class ShadowPlugin:
    """Shadows (see the module docstring); ``builder``: the height map's "cpu" sweep or "gpu" shadow volumes."""

    settings: ShadowSettings = field(default_factory=ShadowSettings)
    builder: str = "cpu"

    def build(self, world: World) -> None:
        s = self.settings
        world.insert(s)
        if s.mode == "none":
            return
        if not world.has(Sunlight):
            world.insert(Sunlight())
        rendering = world.has(SceneGPU)
        if s.height_map:
            if not world.has(Heightmap):
                raise InvalidValueError("the shadow height map needs the city's Heightmap: add the navigation "
                                        "plugin first")
            body = 2.0 * float(world.resource(CrowdTemplate).db.centre[1]) if world.has(CrowdTemplate) else 1.75
            heights = ShadowHeights(self.builder, world.resource(SceneGPU).ctx if rendering else None)
            world.insert(heights.build(world))
            world.declare(SHADOW)
            if world.has(InstanceLayout):
                world.resource(InstanceLayout).add(SHADOW_ATTRIBUTE)
            world.add_system(heights)
            world.add_system(ShadowCoverage(body))
        if not rendering:
            return
        scene = world.resource(SceneGPU)
        gpu = ShadowGPU(scene.ctx, s)
        world.insert(gpu)
        if s.fake:
            world.insert(FakeShadowGPU(scene.ctx, scene.crowd, world.resource(InstanceLayout),
                                       world.resource(ShaderHooks)))
            world.add_system(FakeShadowSelect())
            world.add_system(FakeShadowPass())
        if s.shadow_maps:
            views = world.resource(Views)
            for k in range(s.cascades):
                views.add(View(sun_view_name(k), views.main.camera, None, passes=CASTER_PASSES,
                               polygons=s.polygon_casters))
            world.add_system(ShadowViews())
            world.add_system(ShadowCasterPass())
