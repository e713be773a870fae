"""The rendering plugin: the crowd's template, palettes, views, selection, instance gather and the passes.

``RenderPlugin(width, height).build(world)`` bakes (or loads from the
cache) the impostors of each template (one, or several ``templates`` with
mix weights: engine/render/templates.py), makes a palette table, inserts the main
view (a perspective camera into an offscreen target in the headless GL
context, or the given framebuffer: a window's), the instance layout and
the shader hooks, and adds ImpostorSelect and GatherInstances
(VISIBILITY) and the DRAW passes, in the order listed in :data:`PASSES`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import moderngl
import numpy as np

from components.appearance import PALETTE, TEMPLATE
from components.navigation import ANIM_PHASE
from engine.character.decimate import decimate
from engine.character.model import CharacterModel
from engine.character.procedural import make_walker
from engine.city.model import City
from engine.errors import InvalidValueError
from engine.gl import headless_context
from engine.impostor.baker import BakeParams
from engine.impostor.cache import cached_bake
from engine.impostor.database import ImpostorDatabase
from engine.impostor.layouts import LatLongLayout, ViewLayout
from engine.render.city_gpu import CityGPU
from engine.render.crowd import CrowdTemplate, RenderSettings
from engine.render.crowd_gpu import CrowdGPU
from engine.render.frame import RenderTarget, View, Views
from engine.render.instances import InstanceLayout
from engine.render.lighting import Sunlight
from engine.render.palette import make_palettes
from engine.render.scene_gpu import SceneGPU
from engine.render.shader_library import ShaderHooks
from engine.render.templates import TemplateMember, TemplateSource, assign_templates
from engine.render.view import Camera
from engine.world import World
from systems.impostor_select import GatherInstances, ImpostorSelect
from systems.render_passes import CityPass, ClearPass, ImpostorPass, PolygonPass

PASSES = (ClearPass, CityPass, PolygonPass, ImpostorPass)  # the DRAW phase, in order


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
    polygon_lods: tuple[float, ...] = ()  # triangle fractions of a polygon LOD chain (e.g. THESIS_FRACTIONS)
    templates: tuple[TemplateSource, ...] = ()  # several templates in one crowd (instead of model and db)

    def members(self) -> tuple[TemplateMember, ...]:
        """The crowd's templates: ``templates``, or the one ``model`` (default: the walker) with ``db``, each
        database baked (or read from the cache) where none is given."""
        if self.templates and (self.model is not None or self.db is not None):
            raise InvalidValueError("give RenderPlugin either templates or model/db, not both")
        sources = self.templates or (TemplateSource(self.model or make_walker(), self.db),)
        return tuple(TemplateMember(s.model, s.db or cached_bake(s.model, self.layout, self.bake,
                                                                    progress=self.progress),
                                    tuple(decimate(s.model, f) for f in self.polygon_lods), s.weight)
                     for s in sources)

    def build(self, world: World) -> None:
        members = self.members()
        template = CrowdTemplate(members, make_palettes(self.palettes, len(members[0].model.region_names),
                                                        seed=world.seed))
        world.declare(PALETTE, TEMPLATE, ANIM_PHASE)
        world.agents.constrain("palette", 0, len(template.palettes) - 1)
        world.agents.constrain("template", 0, len(members) - 1)
        ctx = self.ctx or headless_context()
        city = world.resource(City) if world.has(City) else None
        instance_layout, hooks = InstanceLayout(), ShaderHooks()
        world.insert(template)
        world.insert(self.settings)
        world.insert(instance_layout)
        world.insert(hooks)
        if not world.has(Sunlight):
            world.insert(Sunlight())
        views = Views()
        views.add(View("main", Camera(width=self.width, height=self.height),
                       RenderTarget(ctx, self.width, self.height, self.framebuffer)))
        world.insert(views)
        crowd = CrowdGPU(ctx, template, instance_layout, hooks, atlas=self.settings.atlas_format)
        world.insert(SceneGPU(ctx, crowd,
                              CityGPU(ctx, city, hooks) if city is not None else None))
        world.add_chain(ImpostorSelect(), GatherInstances())
        world.add_chain(*(p() for p in PASSES))

    def paint(self, world: World) -> None:
        """Give every agent a random palette row and a template by the templates' weights (world.rng)."""
        agents = world.agents
        agents["palette"] = world.rng.integers(0, self.palettes, agents.count).astype(np.int32)
        agents["template"] = assign_templates(world.resource(CrowdTemplate).weights, agents.count, world.rng)


def main_view(world: World) -> View:
    """The world's first view (the camera the demo moves)."""
    return world.resource(Views).main
