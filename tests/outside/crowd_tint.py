"""A rendering plugin written outside the engine, as a user would: a per-agent tint and a ground ring.

It declares a ``tint`` column (RGB), an instance attribute reading it, a
shader hook that multiplies the lit colour of impostors and polygons by it,
and a pass, between the city and the agents, that draws a yellow ring on
the ground under every agent a view selected. No engine file is edited.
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

TINT = Column("tint", np.float32, (3,), (1.0, 0.35, 0.3), "colour multiplying the agent's lit colour, RGB 0..1")
RING_COLOUR = (1.0, 0.9, 0.1)
SHADERS = Path(__file__).resolve().parent / "shaders"


def ring(inner: float = 0.35, outer: float = 0.5, segments: int = 24, lift: float = 0.03) -> np.ndarray:
    """Triangle-strip vertices (2 * (segments + 1), 3) of a flat annulus ``lift`` m above the feet."""
    a = np.linspace(0.0, 2 * np.pi, segments + 1)
    strip = np.empty((2 * len(a), 3), np.float32)
    for k, r in enumerate((outer, inner)):
        strip[k::2] = np.stack([r * np.sin(a), np.full_like(a, lift), r * np.cos(a)], axis=1)
    return strip


class RingPass(RenderPass):
    """Rings under the agents each view selected (impostors and polygons)."""

    after = ("CityPass",)
    before = ("PolygonPass",)
    needs = (SceneGPU, InstanceLayout)

    def setup(self, world: World) -> None:
        ctx = world.resource(SceneGPU).ctx
        layout = world.resource(InstanceLayout)
        program = build_program(ctx, "tint_ring", "ring.vert", "marker.frag",
                                {"instance_inputs": layout.vertex_glsl(),
                                 "instance_varyings": layout.fragment_glsl()}, folders=(SHADERS,))
        program["marker_colour"].value = RING_COLOUR
        self.shape = InstancedShape(ctx, program, ring(), layout)

    def draw(self, view: View) -> None:
        d = view.draw
        self.shape.draw(np.concatenate([d.impostors[: d.n_impostors], d.polygons[: d.n_polygons]]), view.camera)


@dataclass
class TintPlugin:
    def build(self, world: World) -> None:
        world.declare(TINT)
        world.resource(InstanceLayout).add(InstanceAttribute("tint", "tint", 3, "f", doc="RGB tint"))
        world.resource(ShaderHooks).add(ShaderHook("fragment", "modulate_colour", "lit *= i_tint;",
                                                   programs=("impostor", "polygon"), owner="crowd_tint"))
        world.add_system(RingPass())
