"""The DRAW phase as passes: each pass is a system that draws one thing into every view that takes it.

The render plugin adds them as one chain, in the order of
``systems.rendering.PASSES``: clear, city, polygons, impostors. A plugin
adds its own pass as a :class:`RenderPass` subclass ordered by name
(``after = ("CityPass",)``, ``before = ("ImpostorPass",)``), with no
import of its neighbours needed. A pass draws into every view whose
``passes`` is None or names it; the view's target is bound first.
"""

from __future__ import annotations

import abc

import moderngl

from engine.city.shadow_height import ShadowHeightMap
from engine.city.sky_view import AmbientMap
from engine.render.crowd import RenderSettings
from engine.render.frame import View, Views
from engine.render.light_grid import LightGrid
from engine.render.lighting import Sunlight
from engine.render.lighting_gpu import LightingGPU, LightingSettings
from engine.render.scene_gpu import SceneGPU
from engine.render.shadow_gpu import ShadowGPU
from engine.system import Phase, System


class RenderPass(System):
    """Base of the passes: :meth:`draw` is called once per view that takes this pass."""

    phase = Phase.DRAW
    needs = (Views, SceneGPU)

    def run(self, dt: float) -> None:
        for view in self.world.resource(Views):
            if view.draws(self.label()):
                view.target.use()
                self.draw(view)

    @abc.abstractmethod
    def draw(self, view: View) -> None:
        """Draw this pass into ``view`` (its target is bound)."""

    def light_for(self, view: View):
        """What lights ``view``: the Sunlight, or with the lighting plugin its SceneLight (sky map, lamps); with
        the shadow plugin, wrapped in its ShadowLight (height map, shadow maps)."""
        world = self.world
        light = world.resource(Sunlight)
        if world.has(LightingGPU):
            gpu = world.resource(LightingGPU)
            gpu.upload(world.resource(AmbientMap) if world.has(AmbientMap) else None,
                       world.resource(LightGrid) if world.has(LightGrid) else None)
            light = gpu.light(light, world.resource(LightingSettings), view.camera.eye)
        if world.has(ShadowGPU):
            shadows = world.resource(ShadowGPU)
            shadows.upload(world.resource(ShadowHeightMap) if world.has(ShadowHeightMap) else None)
            light = shadows.light(light, view.camera)
        return light


class ClearPass(RenderPass):
    """Clear colour and depth; depth test on, no face culling (impostor quads are seen from both sides)."""

    def draw(self, view: View) -> None:
        ctx = view.target.ctx
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.CULL_FACE)
        view.target.framebuffer.clear(*view.clear_colour, 1.0, depth=1.0)


class CityPass(RenderPass):
    """The city mesh, lit by the sun (and by the sky map and the lamps, per fragment, with the lighting plugin)."""

    needs = (Views, SceneGPU, Sunlight)

    def draw(self, view: View) -> None:
        city = self.world.resource(SceneGPU).city
        if city is not None:
            city.draw(view.camera, self.light_for(view))


class PolygonPass(RenderPass):
    """Agents within the activation distance: instanced keyframe meshes."""

    needs = (Views, SceneGPU, Sunlight, RenderSettings)

    def draw(self, view: View) -> None:
        if self.world.resource(RenderSettings).polygons:
            d = view.draw
            self.world.resource(SceneGPU).crowd.draw_polygons(d.polygons[: d.n_polygons], d.frame_starts, view.camera,
                                                              self.light_for(view))


class ImpostorPass(RenderPass):
    """Every other visible agent: one instanced draw of impostor quads."""

    needs = (Views, SceneGPU, Sunlight, RenderSettings)

    def draw(self, view: View) -> None:
        settings = self.world.resource(RenderSettings)
        if settings.impostors:
            d, crowd = view.draw, self.world.resource(SceneGPU).crowd
            crowd.set_format(settings.atlas_format)  # a format changed at run time: the pages reload once
            crowd.draw_impostors(d.impostors[: d.n_impostors], view.camera, self.light_for(view),
                                 settings.per_pixel_depth, settings.blend, settings.texture_levels,
                                 antialias=settings.antialias)
