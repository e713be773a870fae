"""Accuracy tools: a template's polygon render beside its impostor, and their error.

A :class:`ViewCamera` looks at the template's centre from a direction and a
distance, with the bake's field of view, so an impostor seen from exactly its
sampling direction and distance covers the same pixels as its bake. Both
renders produce the same G-buffer (albedo + region, normal + depth) and are
shaded by :func:`engine.impostor.shading.shade`; the error (PSNR, SSIM) is
taken over the union of the pixels either render covers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import moderngl
import numpy as np

from engine.camera import gl_bytes, look_at, perspective
from engine.character.gpu import MeshRenderer, gbuffer
from engine.character.model import CharacterModel
from engine.gl import headless_context, read_rgba8
from engine.image_metrics import psnr, ssim
from engine.impostor.database import ImpostorDatabase
from engine.impostor.shading import DEFAULT_PALETTE, shade

QUAD_VERTEX = """
#version 330
uniform mat4 mvp;
in vec3 in_position;
in vec3 in_uvz;  // (u z, v z, z): projective uv on a tilted quad (z: corner depth from the bake eye)
out vec3 v_uvz;
void main() {
    v_uvz = in_uvz;
    gl_Position = mvp * vec4(in_position, 1.0);
}
"""

QUAD_FRAGMENT = """
#version 330
uniform sampler2D albedo_page;
uniform sampler2D normal_page;
uniform bool mirrored;  // a mirrored record shows pixels baked for the mirror image: flip normal x back
in vec3 v_uvz;
layout(location = 0) out vec4 out_albedo;
layout(location = 1) out vec4 out_normal;
void main() {
    vec2 uv = v_uvz.xy / v_uvz.z;
    vec4 albedo = texture(albedo_page, uv);
    if (albedo.a == 0.0) discard;
    out_albedo = albedo;
    vec4 normal = texture(normal_page, uv);
    out_normal = mirrored ? vec4(1.0 - normal.r, normal.gba) : normal;
}
"""


@dataclass(frozen=True)
class ViewCamera:
    """A camera at ``centre + distance * direction`` looking at ``centre``; fov from the bake."""

    direction: np.ndarray
    distance: float
    centre: np.ndarray
    fovy: float
    size: int

    @classmethod
    def like_bake(cls, db: ImpostorDatabase, direction: np.ndarray, distance: float | None = None,
                  size: int | None = None) -> ViewCamera:
        """The bake's camera for ``direction`` (unit (3,)), optionally at another distance or size."""
        d = np.asarray(direction, np.float64)
        d = d / np.linalg.norm(d)
        bake_distance = float(db.params["distance"])
        return cls(d, bake_distance if distance is None else float(distance), np.asarray(db.centre, np.float64),
                   2.0 * math.asin(db.radius / bake_distance), int(db.params["image_size"] if size is None else size))

    @property
    def eye(self) -> np.ndarray:
        return self.centre + self.distance * self.direction

    def view_proj(self, radius: float) -> np.ndarray:
        """Matrix (4, 4) with near and far planes around a sphere of ``radius`` at the centre."""
        up = np.array([0.0, 1.0, 0.0])
        if abs(self.direction[1]) > 0.999:
            up = np.array([0.0, 0.0, -1.0])
        near = max(self.distance - 1.5 * radius, 1e-3)
        return perspective(self.fovy, 1.0, near, self.distance + 1.5 * radius) @ look_at(self.eye, self.centre, up)


class AccuracyRenderer:
    """Renders a template's polygons and single impostor records into G-buffers."""

    def __init__(self, model: CharacterModel, db: ImpostorDatabase, ctx: moderngl.Context | None = None) -> None:
        self.ctx = ctx or headless_context()
        self.model, self.db = model, db
        self.mesh = MeshRenderer(self.ctx, model)
        self.quad_program = self.ctx.program(vertex_shader=QUAD_VERTEX, fragment_shader=QUAD_FRAGMENT)
        self.pages = []
        for albedo, normal in zip(db.albedo_pages, db.normal_pages):
            textures = []
            for image in (albedo, normal):
                tex = self.ctx.texture((image.shape[1], image.shape[0]), 4, np.ascontiguousarray(image).tobytes())
                tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
                textures.append(tex)
            self.pages.append(textures)
        self.quad_vbo = self.ctx.buffer(reserve=4 * 6 * 4)
        self.quad_vao = self.ctx.vertex_array(self.quad_program, [(self.quad_vbo, "3f 3f", "in_position", "in_uvz")])
        self.depths = db.corner_depths()
        self._fbos: dict[int, moderngl.Framebuffer] = {}

    def _target(self, size: int) -> moderngl.Framebuffer:
        if size not in self._fbos:
            self._fbos[size] = gbuffer(self.ctx, size, size)
        fbo = self._fbos[size]
        fbo.use()
        self.ctx.viewport = (0, 0, size, size)
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.disable(moderngl.CULL_FACE)
        fbo.clear(0, 0, 0, 0, depth=1.0)
        return fbo

    def polygon(self, keyframe: int, camera: ViewCamera) -> tuple[np.ndarray, np.ndarray]:
        """G-buffer (albedo, normal), each (size, size, 4) uint8, of the polygon model."""
        fbo = self._target(camera.size)
        self.mesh.draw(keyframe, camera.view_proj(self.db.radius), camera.direction)
        return read_rgba8(fbo, 0).copy(), read_rgba8(fbo, 1).copy()

    def impostor(self, record: int, camera: ViewCamera) -> tuple[np.ndarray, np.ndarray]:
        """G-buffer (albedo, normal) of one impostor record seen by ``camera``."""
        fbo = self._target(camera.size)
        page = int(self.db.page[record])
        if page >= 0:
            u0, v0, u1, v1 = (float(c) for c in self.db.uv[record])
            uv = np.array([[u0, v0], [u1, v0], [u1, v1], [u0, v1]], np.float32)
            z = self.depths[record][:, None]
            quad = np.concatenate([self.db.corners[record], uv * z, z], axis=1)[[0, 1, 3, 2]]
            self.quad_vbo.write(np.ascontiguousarray(quad, dtype=np.float32).tobytes())
            self.quad_program["mvp"].write(gl_bytes(camera.view_proj(self.db.radius)))
            self.pages[page][0].use(0)
            self.pages[page][1].use(1)
            self.quad_program["albedo_page"].value = 0
            self.quad_program["normal_page"].value = 1
            self.quad_program["mirrored"].value = bool(self.db.mirrored[record])
            self.quad_vao.render(moderngl.TRIANGLE_STRIP)
        return read_rgba8(fbo, 0).copy(), read_rgba8(fbo, 1).copy()

    def compare(self, keyframe: int, camera: ViewCamera, record: int | None = None,
                palette: np.ndarray = DEFAULT_PALETTE) -> tuple[float, float]:
        """(PSNR dB, SSIM) of the impostor against the polygons, over the character's pixels.

        ``keyframe`` indexes the database's kept keyframes; ``record``
        defaults to the one the layout's encode picks for the camera.
        """
        if record is None:
            record = self.db.record(keyframe, int(self.db.layout.encode(camera.direction)[0]))
        template_frame = int(self.db.params["kept_keyframes"][keyframe])
        pa, pn = self.polygon(template_frame, camera)
        ia, inn = self.impostor(record, camera)
        mask = (pa[..., 3] > 0) | (ia[..., 3] > 0)
        a, b = shade(pa, pn, palette), shade(ia, inn, palette)
        return psnr(a, b, mask), ssim(a, b, mask)

    def release(self) -> None:
        """Free GPU objects."""
        self.mesh.release()
        for fbo in self._fbos.values():
            fbo.release()
        for textures in self.pages:
            for tex in textures:
                tex.release()
        for obj in (self.quad_vao, self.quad_vbo, self.quad_program):
            obj.release()
