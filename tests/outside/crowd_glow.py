"""A second outside rendering plugin, to compose with the tint plugin: a glow column and a halo pass.

``glow`` (0..1) adds blue light to the agent's colour through the same
hook point the tint uses, and a pass after the impostors draws a cyan
square 2.1 m above every glowing agent.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from components import Column
from engine import World
from engine.render.frame import View
from engine.render.instanced_shape import InstancedShape
from engine.render.instances import InstanceAttribute, InstanceLayout
from engine.render.scene_gpu import SceneGPU
from engine.render.shader_library import ShaderHook, ShaderHooks, build_program
from systems.render_passes import RenderPass

GLOW = Column("glow", np.float32, (), 0.0, "blue glow added to the agent's colour, 0..1")
HALO_COLOUR = (0.1, 0.95, 0.95)
HALO = np.array([[-0.3, 2.1, -0.3], [0.3, 2.1, -0.3], [-0.3, 2.1, 0.3], [0.3, 2.1, 0.3]], np.float32)


class HaloPass(RenderPass):
    """Cyan squares above glowing agents, drawn after every agent."""

    after = ("ImpostorPass",)
    needs = (SceneGPU, InstanceLayout)

    def setup(self, world: World) -> None:
        ctx, layout = world.resource(SceneGPU).ctx, world.resource(InstanceLayout)
        program = build_program(ctx, "glow_halo", "halo.vert", "marker.frag",
                                {"instance_inputs": layout.vertex_glsl(), "instance_varyings": layout.fragment_glsl()},
                                folders=(Path(__file__).resolve().parent / "shaders",))
        program["marker_colour"].value = HALO_COLOUR
        self.shape = InstancedShape(ctx, program, HALO, layout)

    def draw(self, view: View) -> None:
        d = view.draw
        self.shape.draw(np.concatenate([d.impostors[: d.n_impostors], d.polygons[: d.n_polygons]]), view.camera)


@dataclass
class GlowPlugin:
    def build(self, world: World) -> None:
        world.declare(GLOW)
        world.resource(InstanceLayout).add(InstanceAttribute("glow", "glow", 1, "f", doc="blue glow"))
        world.resource(ShaderHooks).add(ShaderHook("fragment", "modulate_colour",
                                                   "lit += i_glow * vec3(0.0, 0.0, 0.8);",
                                                   programs=("impostor", "polygon"), owner="crowd_glow"))
        world.add_system(HaloPass())
