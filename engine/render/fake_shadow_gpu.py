"""Drawing the fake ground shadows (shaders fake_shadow.vert / .frag): one instanced draw of projected quads.

Instance rows come from FakeShadowSelect (systems/fake_shadows) in the
world's InstanceLayout, ``sample`` being the sun-view record. The quad is
drawn 1 cm over the feet, blended ``dst * (1 - strength)`` with depth test
and no depth writes, so the crowd drawn after it is never hidden by it.
The strength is the sun's share of a flat ground's light,
``1 - ambient / (ambient + direct * sin(elevation))`` (luminance), times the
settings' scale: under the shadow the ground keeps its ambient light, as a
shadowed agent does.
"""

from __future__ import annotations

import moderngl
import numpy as np

from engine.render.crowd_gpu import CrowdGPU, sample_table_glsl, set_uniforms, set_view_uniforms
from engine.render.frame import View
from engine.render.instances import InstanceLayout
from engine.render.lighting import Sunlight
from engine.render.shader_library import ShaderHooks, build_program

LIFT = 0.01  # m
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])


def shadow_strength(sun: Sunlight, scale: float = 1.0) -> float:
    """Alpha of a fake shadow under ``sun`` (see the module docstring); 0 with the sun at or below the horizon."""
    direct = float(LUMINANCE @ sun.direct) * max(float(sun.direction[1]), 0.0)
    ambient = float(LUMINANCE @ sun.ambient)
    if direct <= 0.0:
        return 0.0
    return float(scale) * direct / (ambient + direct)


class FakeShadowGPU:
    """The fake shadows' program and instance buffer; ``rows``: this frame's instance rows per view name."""

    def __init__(self, ctx: moderngl.Context, crowd: CrowdGPU, layout: InstanceLayout, hooks: ShaderHooks) -> None:
        self.ctx, self.crowd, self.layout, self.hooks = ctx, crowd, layout, hooks
        self.rows: dict[str, np.ndarray] = {}  # this frame's rows: a slice of ``instances``
        self.instances: dict[str, np.ndarray] = {}  # per view, (agent capacity, lanes), kept between frames
        self.records = np.zeros(0, np.int32)  # per agent: its sun-view record
        self.levels = np.zeros(0, np.int32)
        self.capacity = 0
        self.buffer: moderngl.Buffer | None = None
        self.vao: moderngl.VertexArray | None = None
        self._built_for = None

    def _ensure(self, rows: int) -> None:
        key = (tuple(self.layout.attributes), tuple(self.hooks.hooks), self.crowd.format)
        if key == self._built_for and rows <= self.capacity:
            return
        for obj in (self.vao, self.buffer):
            if obj is not None:
                obj.release()
        self.capacity = max(rows, 2 * self.capacity, 256)
        self.buffer = self.ctx.buffer(reserve=self.capacity * self.layout.floats * 4, dynamic=True)
        generated = {"instance_inputs": self.layout.vertex_glsl(), "instance_varyings": self.layout.fragment_glsl(),
                     "sample_table": sample_table_glsl()}
        self.program = build_program(self.ctx, "fake_shadow", "fake_shadow.vert", "fake_shadow.frag", generated,
                                     self.hooks, switches=self.crowd.atlas_switches())
        fmt, names = self.layout.vao_format(self.program)
        self.vao = self.ctx.vertex_array(self.program, [(self.buffer, fmt, *names)])
        self._built_for = key

    def draw(self, instances: np.ndarray, view: View, sun: Sunlight, scale: float) -> None:
        strength = shadow_strength(sun, scale)
        if len(instances) == 0 or strength <= 0.0:
            return
        self._ensure(len(instances))
        self.buffer.write(np.ascontiguousarray(instances, np.float32).tobytes())
        program = self.program
        set_view_uniforms(program, view.camera)
        set_uniforms(program, {"light_direction": tuple(float(c) for c in sun.direction), "lift": LIFT,
                               "strength": strength})
        unit = self.crowd.bind_atlas(program, 0)
        self.crowd.samples.use(unit)
        program["samples"].value = unit
        ctx, framebuffer = self.ctx, view.target.framebuffer
        ctx.enable(moderngl.BLEND)
        ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
        framebuffer.depth_mask = False
        try:
            self.vao.render(moderngl.TRIANGLE_STRIP, vertices=4, instances=len(instances))
        finally:
            framebuffer.depth_mask = True
            ctx.disable(moderngl.BLEND)

    def release(self) -> None:
        for obj in (self.vao, self.buffer):
            if obj is not None:
                obj.release()
        self.vao = self.buffer = None
