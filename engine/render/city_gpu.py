"""Drawing the city mesh: flat-shaded triangles with sun and ambient light."""

from __future__ import annotations

import moderngl
import numpy as np

from engine.camera import gl_bytes
from engine.city.model import City
from engine.render.lighting import LIGHT_GLSL, Sunlight
from engine.render.view import Camera

VERTEX = """
#version 330
uniform mat4 view_proj;    // camera-relative
uniform vec3 eye_offset;   // model origin minus eye, m
in vec3 in_position;
in vec3 in_normal;
in vec3 in_colour;
out vec3 v_normal;
out vec3 v_colour;
void main() {
    v_normal = in_normal;
    v_colour = in_colour;
    gl_Position = view_proj * vec4(in_position + eye_offset, 1.0);
}
"""

FRAGMENT = """
#version 330
""" + LIGHT_GLSL + """
in vec3 v_normal;
in vec3 v_colour;
out vec4 colour;
void main() { colour = vec4(shade(v_colour, v_normal), 1.0); }
"""


class CityGPU:
    """The city's triangles, each with its face normal and a colour by height (ground, steps, walls, roofs)."""

    def __init__(self, ctx: moderngl.Context, city: City) -> None:
        mesh = city.mesh()
        tri = np.asarray(mesh.vertices, np.float64)[np.asarray(mesh.faces)]  # (T, 3, 3)
        normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        length = np.linalg.norm(normal, axis=1, keepdims=True)
        normal = np.where(length > 0, normal / np.where(length > 0, length, 1), [0.0, 1.0, 0.0])
        normal[normal[:, 1] < -0.99] *= -1  # downward faces (from either winding) are seen from above
        top = tri[:, :, 1].max(axis=1)
        colour = np.where(top[:, None] < 0.05, [0.52, 0.52, 0.50],
                          np.where(top[:, None] < 1.5, [0.62, 0.58, 0.52], [0.78, 0.74, 0.68]))
        wall = np.abs(normal[:, 1]) < 0.5
        colour[wall] *= 0.92
        data = np.concatenate([tri.reshape(-1, 3), np.repeat(normal, 3, axis=0), np.repeat(colour, 3, axis=0)], axis=1)
        self.program = ctx.program(vertex_shader=VERTEX, fragment_shader=FRAGMENT)
        self.vbo = ctx.buffer(data.astype(np.float32).tobytes())
        self.vao = ctx.vertex_array(self.program, [(self.vbo, "3f 3f 3f", "in_position", "in_normal", "in_colour")])
        self.triangles = len(tri)

    def draw(self, camera: Camera, light: Sunlight) -> None:
        self.program["view_proj"].write(gl_bytes(camera.view_proj_rel()))
        self.program["eye_offset"].value = tuple(float(c) for c in -camera.eye)
        light.apply(self.program)
        self.vao.render(moderngl.TRIANGLES)

    def release(self) -> None:
        for obj in (self.vao, self.vbo, self.program):
            obj.release()
