"""Polygon rendering of a character template into the impostor G-buffer.

Two colour attachments, both RGBA8:

- 0: albedo RGB, region + 1 in alpha (0 = empty pixel);
- 1: object-space normal * 0.5 + 0.5 in RGB, depth in alpha: the signed
  distance of the surface from the template's centre towards the eye,
  divided by the template radius, mapped from [-1, 1] to [0, 1].

The baker and the accuracy tools both use it, so the polygon reference and
the impostors hold exactly the same kind of data.
"""

from __future__ import annotations

import moderngl
import numpy as np

from engine.camera import gl_bytes
from engine.character.model import CharacterModel

VERTEX_SHADER = """
#version 330
uniform mat4 mvp;
in vec3 in_position;
in vec3 in_normal;
in vec3 in_albedo;
in float in_region;
out vec3 v_position;
out vec3 v_normal;
out vec3 v_albedo;
flat out float v_region;
void main() {
    v_position = in_position;
    v_normal = in_normal;
    v_albedo = in_albedo;
    v_region = in_region;
    gl_Position = mvp * vec4(in_position, 1.0);
}
"""

FRAGMENT_SHADER = """
#version 330
uniform vec3 centre;
uniform vec3 towards_eye;
uniform float radius;
in vec3 v_position;
in vec3 v_normal;
in vec3 v_albedo;
flat in float v_region;
layout(location = 0) out vec4 out_albedo;
layout(location = 1) out vec4 out_normal;
void main() {
    vec3 n = normalize(v_normal);
    float depth = clamp(dot(v_position - centre, towards_eye) / radius, -1.0, 1.0);
    out_albedo = vec4(v_albedo, (v_region + 1.0) / 255.0);
    out_normal = vec4(n * 0.5 + 0.5, depth * 0.5 + 0.5);
}
"""


class MeshRenderer:
    """GPU copy of a template's keyframes; draws one keyframe into a G-buffer framebuffer."""

    def __init__(self, ctx: moderngl.Context, model: CharacterModel) -> None:
        self.ctx, self.model = ctx, model
        self.program = ctx.program(vertex_shader=VERTEX_SHADER, fragment_shader=FRAGMENT_SHADER)
        self.index = ctx.buffer(model.faces.astype(np.uint32).tobytes())
        shared = np.concatenate([model.albedo, model.region[:, None].astype(np.float32)], axis=1)
        self.shared = ctx.buffer(np.ascontiguousarray(shared, dtype=np.float32).tobytes())
        self.frames = []
        for k in range(model.keyframes):
            data = np.concatenate([model.vertices[k], model.normals[k]], axis=1).astype(np.float32)
            vbo = ctx.buffer(data.tobytes())
            vao = ctx.vertex_array(
                self.program,
                [(vbo, "3f 3f", "in_position", "in_normal"), (self.shared, "3f 1f", "in_albedo", "in_region")],
                index_buffer=self.index,
            )
            self.frames.append((vbo, vao))
        self.centre, self.radius = model.bounding_sphere()

    def draw(self, keyframe: int, mvp: np.ndarray, towards_eye: np.ndarray) -> None:
        """Draw keyframe ``keyframe`` with ``mvp`` (4, 4) into the bound framebuffer."""
        self.program["mvp"].write(gl_bytes(mvp))
        self.program["centre"].value = tuple(float(c) for c in self.centre)
        self.program["towards_eye"].value = tuple(float(c) for c in towards_eye)
        self.program["radius"].value = float(self.radius)
        self.frames[keyframe][1].render(moderngl.TRIANGLES)

    def release(self) -> None:
        """Free the GPU buffers."""
        for vbo, vao in self.frames:
            vao.release()
            vbo.release()
        for obj in (self.shared, self.index, self.program):
            obj.release()
        self.frames = []


def gbuffer(ctx: moderngl.Context, width: int, height: int) -> moderngl.Framebuffer:
    """Framebuffer with the two RGBA8 attachments and a float depth buffer."""
    return ctx.framebuffer(
        color_attachments=[ctx.texture((width, height), 4), ctx.texture((width, height), 4)],
        depth_attachment=ctx.depth_texture((width, height)),
    )
