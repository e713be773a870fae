"""The rendering plugin: the crowd's template, palettes, camera, light, selection and drawing.

``RenderPlugin(width, height).build(world)`` bakes (or loads from the
cache) the template's impostors, makes a palette table, and adds
ImpostorSelect (VISIBILITY) and CrowdDraw (DRAW) with an offscreen target
in the headless GL context, or the given framebuffer (a window's).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import moderngl
import numpy as np

from components.appearance import PALETTE
from components.navigation import ANIM_PHASE
from engine.character.model import CharacterModel
from engine.character.procedural import make_walker
from engine.city.model import City
from engine.gl import headless_context
from engine.impostor.baker import BakeParams
from engine.impostor.cache import cached_bake
from engine.impostor.database import ImpostorDatabase
from engine.impostor.layouts import LatLongLayout, ViewLayout
from engine.render.lighting import Sunlight
from engine.render.palette import make_palettes
from engine.render.view import Camera
from engine.world import World
from systems.crowd_draw import CrowdDraw, RenderTarget
from systems.impostor_select import CrowdTemplate, DrawList, ImpostorSelect, RenderSettings


@dataclass
class RenderPlugin:
    """Rendering of a crowd (see the module docstring)."""

    width: int = 1024
    height: int = 768
    model: CharacterModel | None = None
    db: ImpostorDatabase | None = None
    layout: ViewLayout = field(default_factory=LatLongLayout)
    bake: BakeParams = field(default_factory=BakeParams)
    palettes: int = 64
    settings: RenderSettings = field(default_factory=RenderSettings)
    ctx: moderngl.Context | None = None
    framebuffer: moderngl.Framebuffer | None = None
    progress: bool = True

    def build(self, world: World) -> None:
        model = self.model or make_walker()
        db = self.db or cached_bake(model, self.layout, self.bake, progress=self.progress)
        template = CrowdTemplate(model, db, make_palettes(self.palettes, len(model.region_names), seed=world.seed))
        world.declare(PALETTE, ANIM_PHASE)
        ctx = self.ctx or headless_context()
        city = world.resource(City) if world.has(City) else None
        world.insert(template)
        world.insert(self.settings)
        world.insert(DrawList())
        if not world.has(Camera):
            world.insert(Camera(width=self.width, height=self.height))
        if not world.has(Sunlight):
            world.insert(Sunlight())
        world.insert(RenderTarget(ctx, self.width, self.height, template, city, self.framebuffer))
        world.add_system(ImpostorSelect())
        world.add_system(CrowdDraw())

    def paint(self, world: World) -> None:
        """Give every agent a random palette row (world.rng)."""
        agents = world.agents
        agents["palette"] = world.rng.integers(0, self.palettes, agents.count).astype(np.int32)
