"""Drawing the city mesh: flat-shaded triangles lit by the shared light (shaders city.vert / city.frag), and its
casters (every triangle above the ground) depth only into the sun's shadow maps."""

from __future__ import annotations

import moderngl
import numpy as np

from engine.city.model import City
from engine.gl import buffer_layout
from engine.render.crowd_gpu import set_view_uniforms
from engine.render.lighting import ProgramLight
from engine.render.shader_library import ProgramVariants, ShaderHooks, build_program
from engine.render.view import Camera

GROUND, STEP, WALL_TOP = (0.52, 0.52, 0.50), (0.62, 0.58, 0.52), (0.78, 0.74, 0.68)
CASTS_ABOVE = 0.05  # m: triangles whose top is lower lie on the ground and cast no shadow


class CityGPU:
    """The city's triangles, each with its face normal and a colour by height (ground, steps, walls, roofs)."""

    def __init__(self, ctx: moderngl.Context, city: City, hooks: ShaderHooks | None = None) -> None:
        self.ctx, self.hooks = ctx, hooks or ShaderHooks()
        mesh = city.mesh()
        tri = np.asarray(mesh.vertices, np.float64)[np.asarray(mesh.faces)]  # (T, 3, 3)
        normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        length = np.linalg.norm(normal, axis=1, keepdims=True)
        normal = np.where(length > 0, normal / np.where(length > 0, length, 1), [0.0, 1.0, 0.0])
        normal[normal[:, 1] < -0.99] *= -1  # downward faces (from either winding) are seen from above
        top = tri[:, :, 1].max(axis=1)
        colour = np.where(top[:, None] < 0.05, GROUND, np.where(top[:, None] < 1.5, STEP, WALL_TOP))
        wall = np.abs(normal[:, 1]) < 0.5
        colour[wall] *= 0.92
        data = np.concatenate([tri.reshape(-1, 3), np.repeat(normal, 3, axis=0), np.repeat(colour, 3, axis=0)], axis=1)
        self.vbo = ctx.buffer(data.astype(np.float32).tobytes())
        self.triangles = len(tri)
        casters = data.reshape(-1, 3, 9)[top > CASTS_ABOVE]  # the ground shadows nothing: not drawn into shadow maps
        self.caster_vbo = ctx.buffer(casters.astype(np.float32).tobytes()) if len(casters) else None
        self._built_for = None
        self.variants: ProgramVariants | None = None
        self.caster_vao = None

    def _ensure(self) -> None:
        key = tuple(self.hooks.hooks)
        if key == self._built_for:
            return
        if self.variants is not None:
            self.variants.clear()
        self.variants = ProgramVariants(self.ctx, "city", "city.vert", "city.frag", self._arrays, hooks=self.hooks)
        if self.caster_vbo is not None:
            if self.caster_vao is not None:
                self.caster_vao.release()
            self.depth_program = build_program(self.ctx, "city_depth", "city.vert", "depth_only.frag")
            self.caster_vao = self.ctx.vertex_array(self.depth_program, [(self.caster_vbo, "3f 24x", "in_vertex")])
        self._built_for = key

    def _arrays(self, program: moderngl.Program) -> list[moderngl.VertexArray]:
        fmt, names = buffer_layout(program, [("3f", "in_vertex"), ("3f", "in_normal"), ("3f", "in_colour")])
        return [self.ctx.vertex_array(program, [(self.vbo, fmt, *names)])]

    def draw(self, camera: Camera, light: ProgramLight) -> None:
        self._ensure()
        program, (vao,) = self.variants.get(light.switches())
        set_view_uniforms(program, camera)
        program["eye_offset"].value = tuple(float(c) for c in -camera.eye)
        light.apply(program)
        vao.render(moderngl.TRIANGLES)

    def draw_depth(self, camera: Camera) -> None:
        """Depth only, without the ground: the city as a shadow caster."""
        self._ensure()
        if self.caster_vao is None:
            return
        set_view_uniforms(self.depth_program, camera)
        self.depth_program["eye_offset"].value = tuple(float(c) for c in -camera.eye)
        self.caster_vao.render(moderngl.TRIANGLES)

    def release(self) -> None:
        if self.variants is not None:
            self.variants.clear()
        for obj in (self.caster_vao, self.vbo, self.caster_vbo):
            if obj is not None:
                obj.release()
