"""The DRAW phase: the city, the near agents as polygons, the rest as impostors, into one target.

:class:`RenderTarget` owns the GL objects of a scene (an offscreen
framebuffer, or the window's), :class:`CrowdDraw` draws the frame the
selection packed. No GL object is made or released per frame, except when
the instance buffer has to grow.
"""

from __future__ import annotations

from dataclasses import dataclass

import moderngl
import numpy as np

from engine.city.model import City
from engine.render.city_gpu import CityGPU
from engine.render.crowd_gpu import CrowdGPU
from engine.render.lighting import Sunlight
from engine.render.view import Camera
from engine.system import Phase, System
from systems.impostor_select import CrowdTemplate, DrawList, ImpostorSelect, RenderSettings

SKY = (0.62, 0.72, 0.85)


class RenderTarget:
    """GL context, the frame's framebuffer and the scene's GPU state."""

    def __init__(self, ctx: moderngl.Context, width: int, height: int, template: CrowdTemplate,
                 city: City | None, framebuffer: moderngl.Framebuffer | None = None) -> None:
        self.ctx, self.width, self.height = ctx, int(width), int(height)
        self.owns_framebuffer = framebuffer is None
        self.framebuffer = framebuffer or ctx.framebuffer(
            color_attachments=[ctx.renderbuffer((self.width, self.height), 4)],
            depth_attachment=ctx.depth_renderbuffer((self.width, self.height)))
        self.crowd = CrowdGPU(ctx, template.db, template.model, template.palettes)
        self.city = CityGPU(ctx, city) if city is not None else None

    def read(self) -> np.ndarray:
        """The last frame as (height, width, 3) uint8, top row first."""
        data = self.framebuffer.read(components=3, dtype="f1")
        return np.frombuffer(data, np.uint8).reshape(self.height, self.width, 3)[::-1].copy()

    def release(self) -> None:
        self.crowd.release()
        if self.city is not None:
            self.city.release()
        if self.owns_framebuffer:
            self.framebuffer.release()


class CrowdDraw(System):
    """Draw city, polygons and impostors for the camera."""

    phase = Phase.DRAW
    after = (ImpostorSelect,)
    needs = (RenderTarget, DrawList, Camera, RenderSettings, Sunlight)

    def run(self, dt: float) -> None:
        target, draw = self.world.resource(RenderTarget), self.world.resource(DrawList)
        camera, settings = self.world.resource(Camera), self.world.resource(RenderSettings)
        light = self.world.resource(Sunlight)
        ctx = target.ctx
        target.framebuffer.use()
        ctx.viewport = (0, 0, target.width, target.height)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.CULL_FACE)
        target.framebuffer.clear(*SKY, 1.0, depth=1.0)
        if target.city is not None:
            target.city.draw(camera, light)
        if settings.polygons:
            target.crowd.draw_polygons(draw.polygons[: draw.n_polygons], draw.frame_starts, camera, light)
        if settings.impostors:
            target.crowd.draw_impostors(draw.impostors[: draw.n_impostors], camera, light, settings.per_pixel_depth,
                                        settings.blend)
