"""Building the demo's scene: a city crowd that walks and is drawn.

:func:`build_scene` makes the world the city demo, the GL tests and the
frame benchmark share: NavigationPlugin (procedural city or ``city``),
RenderPlugin (procedural walker or ``character``: one spec or several, each
template with its weight and its own stride; impostors from the bake
cache), LightingPlugin (the ambient map; at night also the street lamps and
lanterns of game/night.py), ShadowPlugin (the sun's shadows, in the mode
asked for), agents spawned and painted, user plugins added.
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import moderngl
import numpy as np

from engine import InvalidValueError, World, load_plugin
from engine.character.decimate import THESIS_FRACTIONS
from engine.character.gait import measured_cycle_length
from engine.character.spec import CharacterOptions
from engine.character.template import load_templates
from engine.city.model import load_city
from engine.city.procedural import make_city
from engine.impostor.baker import bake_for_activation
from engine.render.crowd import RenderSettings
from engine.render.lighting import Sunlight
from engine.render.lights import PointLights
from engine.render.shadow_gpu import ShadowSettings
from engine.render.sun_position import (DEFAULT_DATE, DEFAULT_LATITUDE, direction_from_angles, parse_angles,
                                        parse_time, solar_direction)
from engine.render.frame import Views
from game.night import NIGHT_SKY, NIGHT_SUN, light_the_night
from systems.lighting import LightingPlugin
from systems.locomotion import Gait
from systems.navigation import NavigationPlugin
from systems.navigation_settings import NavigationSettings
from systems.culling import CullingPlugin, CullingSettings
from systems.rendering import RenderPlugin
from systems.shadows import ShadowPlugin


@dataclass
class SceneOptions:
    """What the demo is asked for (command line or TOML config)."""

    agents: int = 10_000
    seed: int = 0
    width: int = 1024
    height: int = 768
    character: str | list[str] = "default"  # one spec or several (engine/character/template.py load_templates)
    character_options: CharacterOptions = field(default_factory=CharacterOptions)  # for every character
    city: Path | None = None
    city_up: str = "y"
    plugins: list[str] = field(default_factory=list)
    keyframes: int | None = None
    mirror: bool = False
    polygon_lods: bool = False  # near agents from the thesis' 4-level polygon LOD chain (needs the lod extra)
    activation: float = 12.0
    per_pixel_depth: bool = True
    city_size: float | None = None  # m; default: 240 m a side per 10,000 agents (at least 240 m; night 560 m)
    scene: str = "day"  # "day": sun and ambient map; "night": sun below the horizon, street lamps, lanterns
    lamps: int = 1200  # night: street lamps
    ambient_map: bool = True  # the sky-view factor on the crowd and the city
    point_lights: bool = False  # the lamp machinery (columns, gather, city tiles) by day too (always at night)
    shadows: str = "thesis"  # none | thesis | shadowmap | hybrid (systems/shadows.py)
    sun: str | None = None  # day: "AZ,EL" degrees
    sun_time: str | None = None  # day: "HH:MM" local solar time, at latitude and date
    latitude: float = DEFAULT_LATITUDE
    date: str = DEFAULT_DATE
    culling: str = "2.5d"  # none | 2.5d | hiz (systems/culling)
    rerouting: str = "at_once"  # at_once | spread (NavigationSettings.rerouting; the demo's command line: spread)

    def sun_direction(self) -> np.ndarray | None:
        """The day sun's direction asked for (None: the default sun); a clear error for both or bad values."""
        if self.sun is not None and self.sun_time is not None:
            raise InvalidValueError("give the sun as --sun AZ,EL or as --sun-time HH:MM, not both")
        if self.sun is not None:
            return direction_from_angles(*parse_angles(self.sun))
        if self.sun_time is not None:
            return solar_direction(parse_time(self.sun_time), self.latitude, self.date)
        return None


# Peak memory of the demo's setup and first frame, measured with /usr/bin/time -v on
# `python game/city_demo.py --headless --frames 1 --agents 1000000`: 3.49 GB (the city grows with the crowd).
BYTES_PER_AGENT = 3_300
NIGHT_CITY_SIZE = 560.0  # m: a procedural city that takes 1,200 lamps 9 m apart along its building fronts
BASE_BYTES = 400_000_000


def estimate_bytes(agents: int) -> int:
    """Memory the demo scene needs for ``agents`` (see BYTES_PER_AGENT)."""
    return BASE_BYTES + BYTES_PER_AGENT * int(agents)


def available_bytes() -> int:
    """Memory available to this process now (Linux MemAvailable; else physical memory)."""
    try:
        with open("/proc/meminfo") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def check_memory(agents: int) -> None:
    """Refuse a crowd whose scene would not fit in memory; say the estimate for big ones."""
    need, have = estimate_bytes(agents), available_bytes()
    if need > 0.9 * have:
        raise InvalidValueError(f"{agents} agents need about {need / 1e9:.1f} GB; {have / 1e9:.1f} GB is available "
                                f"(use fewer agents)")
    if need > 2e9:
        print(f"throng: {agents} agents need about {need / 1e9:.1f} GB of {have / 1e9:.1f} GB available",
              file=sys.stderr)


def template_gait(sources, fallback: Gait) -> Gait:
    """Each template's own stride: its model's cycle length, else the one its keyframes' ground foot shows
    (engine/character/gait.py), else the fallback's."""
    lengths = tuple(s.model.cycle_length or measured_cycle_length(s.model) or fallback.cycle_length for s in sources)
    return Gait(lengths[0], lengths if len(lengths) > 1 else ())


def build_scene(options: SceneOptions, ctx: moderngl.Context | None = None,
                framebuffer: moderngl.Framebuffer | None = None, progress: bool = True):
    """(world, navigation plugin, render plugin), finalised and ready to step."""
    check_memory(options.agents)
    if options.scene not in ("day", "night"):
        raise InvalidValueError(f"scene must be 'day' or 'night', got {options.scene!r}")
    night = options.scene == "night"
    world = World(seed=options.seed, capacity=max(options.agents, 1))
    if options.city:
        city = load_city(options.city, up=options.city_up)
    else:
        size = options.city_size or max(240.0 * math.sqrt(max(options.agents, 10_000) / 10_000),
                                        NIGHT_CITY_SIZE if night else 0.0)
        city = make_city(seed=options.seed, size=size)
    navigation = NavigationPlugin(city=city, settings=NavigationSettings(rerouting=options.rerouting))
    world.add_plugin(navigation)
    sun = options.sun_direction()
    if night:
        if sun is not None:
            raise InvalidValueError("the night scene has its own moonless sky: --sun and --sun-time are for the day")
        world.insert(NIGHT_SUN)
    elif sun is not None:
        world.insert(Sunlight(direction=sun))
    sources = load_templates(options.character, options.character_options)
    radius = max(s.model.bounding_sphere()[1] for s in sources)  # one image size for every template of the crowd
    render = RenderPlugin(width=options.width, height=options.height, templates=sources,
                          bake=bake_for_activation(options.activation or 12.0, radius,
                                                   keyframes=options.keyframes, mirror=options.mirror),
                          settings=RenderSettings(activation=options.activation,
                                                  per_pixel_depth=options.per_pixel_depth),
                          ctx=ctx, framebuffer=framebuffer, progress=progress,
                          polygon_lods=THESIS_FRACTIONS if options.polygon_lods else ())
    world.add_plugin(render)
    lights = PointLights()
    lamps = night or bool(options.point_lights)
    if options.ambient_map or lamps:
        world.add_plugin(LightingPlugin(lights=lights, ambient_map=options.ambient_map, lamps=lamps))
    world.add_plugin(ShadowPlugin(ShadowSettings(mode=options.shadows)))
    world.add_plugin(CullingPlugin(CullingSettings(method=options.culling)))
    world.insert(template_gait(sources, world.resource(Gait)))
    for spec in options.plugins:
        world.add_plugin(load_plugin(spec))
    navigation.spawn(world, options.agents)
    render.paint(world)
    if night:
        light_the_night(world, lights, options.lamps)
        for view in world.resource(Views):
            view.clear_colour = NIGHT_SKY
    world.finalize()
    return world, navigation, render
