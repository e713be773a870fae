"""The lighting plugin: the ambient map and point lights on the crowd and the city (METHOD.md section 5).

``LightingPlugin(lights).build(world)`` (after the navigation plugin, for the
heightmap, and after the render plugin when the world renders):

- ambient map (``ambient_map=True``): the heightmap's sky-view factor
  (engine/city/sky_view.py, cached by the heightmap's content), the
  ``ambient`` column, AmbientLookup (SAMPLE) and an ``ambient`` instance
  attribute; the city's surfaces read the same map per fragment;
- lamps (``lamps=True``): the PointLights resource (``lights``, or an empty
  set to fill later), the LightGrid, BinLights and LightGather (SAMPLE),
  four per-agent columns (three of them packed into the one ``lamp_code``
  instance attribute); the city is lit per
  fragment from the same grid, as light-index tiles;
- LightingSettings (the switches: lamps, per-pixel, specular, ambient map)
  and, in a rendering world, LightingGPU (the textures).

Only what is asked for is added: a scene without lamps carries no lamp
columns, instance lanes or systems.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from components.lighting import AMBIENT, KEY_LIGHT_COLOUR, KEY_LIGHT_DIRECTION, LAMP_CODE, LAMP_LIGHT
from engine.city.heightmap import Heightmap
from engine.city.sky_view import DIRECTIONS, cached_ambient_map
from engine.errors import InvalidValueError
from engine.render.crowd import CrowdTemplate
from engine.render.instances import InstanceAttribute, InstanceLayout
from engine.render.light_grid import LightGrid
from engine.render.lighting_gpu import LightingGPU, LightingSettings
from engine.render.lights import PointLights
from engine.render.scene_gpu import SceneGPU
from engine.world import World
from systems.ambient_light import AmbientLookup
from systems.point_lights import BinLights, LightGather

LIGHT_ATTRIBUTE = InstanceAttribute("lamp_code", LAMP_CODE.name, 3, "i",
                                    doc="point lights: flat sum, key colour, key direction (light_code.py)")
AMBIENT_ATTRIBUTE = InstanceAttribute("ambient", AMBIENT.name, 1, "f", doc="sky-view factor 0..1")


@dataclass
class LightingPlugin:
    """Ambient map and point lights (see the module docstring)."""

    lights: PointLights | None = None
    ambient_map: bool = True
    lamps: bool = True
    directions: int = DIRECTIONS  # azimuths of the sky-view sweep
    settings: LightingSettings = field(default_factory=LightingSettings)
    lift: float | None = None  # m over the feet where lamps are evaluated (default: the template's centre, or 0.9)

    def build(self, world: World) -> None:
        layout = world.resource(InstanceLayout) if world.has(InstanceLayout) else None
        world.insert(self.settings)
        if self.ambient_map:
            if not world.has(Heightmap):
                raise InvalidValueError("the ambient map needs the city's Heightmap: add the navigation plugin first")
            world.insert(cached_ambient_map(world.resource(Heightmap), self.directions))
            world.declare(AMBIENT)
            if layout is not None:
                layout.add(AMBIENT_ATTRIBUTE)
            world.add_system(AmbientLookup())
        if self.lamps:
            world.insert(self.lights if self.lights is not None else PointLights())
            world.insert(LightGrid())
            world.declare(LAMP_LIGHT, KEY_LIGHT_DIRECTION, KEY_LIGHT_COLOUR, LAMP_CODE)
            if layout is not None:
                layout.add(LIGHT_ATTRIBUTE)
            lift = self.lift
            if lift is None:
                lift = float(world.resource(CrowdTemplate).db.centre[1]) if world.has(CrowdTemplate) else 0.9
            world.add_system(BinLights())
            world.add_system(LightGather(lift))
        if world.has(SceneGPU):
            world.insert(LightingGPU(world.resource(SceneGPU).ctx))


LIGHTING_SYSTEMS = ("BinLights", "LightGather", "AmbientLookup")  # their timings make metrics' lighting_ms
