"""Drawing the crowd: impostors in one instanced pass, near agents as instanced polygons.

Impostors: all atlas pages live in one texture array and the sample table
(quad corners, UV rectangle, mirror flag) in a float texture, so a single
instanced draw covers every visible impostor (instances arrive grouped by
page for texture locality). The vertex shader turns the record's quad by
the agent's heading (the quad keeps its baked orientation; it is not a
camera-facing billboard); the fragment shader alpha-tests, looks the
region up in the agent's palette (one pass for every region), lights the
baked normal, and optionally moves the fragment's depth by the baked
per-pixel depth so impostors meet buildings and each other correctly.
In blended mode (lat-long layouts) the four samples around the eye
direction are weighted bilinearly in azimuth and elevation; each is read
where the eye ray meets its own quad, and the colours are blended after
the palette and the light, so colour variety survives the blend.

Polygons: each keyframe mesh is drawn instanced for the agents in that
keyframe, with the same palette and light.
"""

from __future__ import annotations

import moderngl
import numpy as np

from engine.camera import gl_bytes
from engine.character.model import CharacterModel
from engine.impostor.database import ImpostorDatabase
from engine.render.lighting import LIGHT_GLSL, Sunlight
from engine.render.view import Camera

INSTANCE_FLOATS = 8  # x, y, z (camera-relative), heading, record or keyframe, palette, 0, 0

TURN_GLSL = """
vec3 turn(vec3 p, float h) {  // rotation about +Y by h: +Z goes to (sin h, 0, cos h)
    float c = cos(h), s = sin(h);
    return vec3(c * p.x + s * p.z, p.y, -s * p.x + c * p.z);
}
"""

IMPOSTOR_VERTEX = """
#version 330
uniform mat4 view_proj;
uniform sampler2D samples;  // per record: 4 corners, uv rect, (normal, page), (mirrored, depth)
uniform bool blend;         // blended mode: the 4 lat-long samples around the view, weighted
uniform ivec2 rings;        // azimuths, elevations of the lat-long layout (0, 0: no blending)
uniform float centre_y;     // template centre above the feet, m
in vec4 in_instance_a;      // x, y, z, heading
in vec4 in_instance_b;      // record, palette, -, -
out vec2 v_uv;
flat out int v_record;
flat out int v_palette;
flat out float v_heading;
flat out ivec4 v_blend_records;
flat out vec4 v_blend_weights;
flat out vec3 v_offset;
out vec3 v_position;
""" + TURN_GLSL + """
void blend_neighbours(int record, vec3 offset, float heading) {
    // bilinear weights in (azimuth, elevation) over the 4 samples around the eye direction
    int views = rings.x * rings.y;
    int frame = record / views;
    vec3 v = -(offset + vec3(0.0, centre_y, 0.0));
    vec3 local = turn(v, -heading);
    float phi = atan(local.x, local.z);
    if (phi < 0.0) phi += 6.283185307;
    float theta = atan(max(local.y, 0.0), length(local.xz));
    float fa = phi / (6.283185307 / float(rings.x));
    float fr = clamp(theta / (1.570796327 / float(rings.y - 1)), 0.0, float(rings.y - 1));
    int a0 = int(floor(fa)) % rings.x;
    int a1 = (a0 + 1) % rings.x;
    int r0 = min(int(floor(fr)), rings.y - 1);
    int r1 = min(r0 + 1, rings.y - 1);
    float wa = fract(fa), wr = fr - float(r0);
    int base = frame * views;
    v_blend_records = ivec4(base + r0 * rings.x + a0, base + r0 * rings.x + a1,
                            base + r1 * rings.x + a0, base + r1 * rings.x + a1);
    v_blend_weights = vec4((1.0 - wa) * (1.0 - wr), wa * (1.0 - wr), (1.0 - wa) * wr, wa * wr);
}
void main() {
    int record = int(in_instance_b.x + 0.5);
    v_blend_records = ivec4(record, record, record, record);
    v_blend_weights = vec4(1.0, 0.0, 0.0, 0.0);
    v_offset = in_instance_a.xyz;
    if (blend && rings.x > 0) blend_neighbours(record, in_instance_a.xyz, in_instance_a.w);
    int corner = gl_VertexID == 2 ? 3 : (gl_VertexID == 3 ? 2 : gl_VertexID);  // strip order 0 1 3 2
    vec3 local = texelFetch(samples, ivec2(corner, record), 0).xyz;
    vec4 rect = texelFetch(samples, ivec2(4, record), 0);
    v_uv = vec2(corner == 1 || corner == 2 ? rect.z : rect.x, corner >= 2 ? rect.w : rect.y);
    v_record = record;
    v_palette = int(in_instance_b.y + 0.5);
    v_heading = in_instance_a.w;
    v_position = in_instance_a.xyz + turn(local, in_instance_a.w);
    gl_Position = view_proj * vec4(v_position, 1.0);
}
"""

IMPOSTOR_FRAGMENT = """
#version 330
uniform sampler2DArray albedo_pages;
uniform sampler2DArray normal_pages;
uniform sampler2D samples;
uniform sampler2D palettes;   // (regions, palettes) RGBA8
uniform mat4 view_proj;
uniform bool per_pixel_depth;
uniform bool blend;
uniform float template_radius;
in vec2 v_uv;
flat in int v_record;
flat in int v_palette;
flat in float v_heading;
flat in ivec4 v_blend_records;
flat in vec4 v_blend_weights;
flat in vec3 v_offset;
in vec3 v_position;
out vec4 colour;
""" + LIGHT_GLSL + TURN_GLSL + """
vec4 sample_colour(int record, vec2 uv, out float towards_eye) {
    // lit colour of one record at uv (alpha 0 where the record shows nothing)
    float page = texelFetch(samples, ivec2(5, record), 0).w;
    vec4 albedo = texture(albedo_pages, vec3(uv, page));
    towards_eye = 0.0;
    if (albedo.a == 0.0) return vec4(0.0);
    int region = int(albedo.a * 255.0 + 0.5) - 1;
    vec3 base = albedo.rgb * texelFetch(palettes, ivec2(region, v_palette), 0).rgb;
    vec4 baked = texture(normal_pages, vec3(uv, page));
    vec4 extra = texelFetch(samples, ivec2(6, record), 0);  // mirrored, plane depth
    vec3 n = baked.xyz * 2.0 - 1.0;
    if (extra.x > 0.5) n.x = -n.x;
    towards_eye = (baked.w * 2.0 - 1.0) * template_radius - extra.y;
    return vec4(shade(base, turn(n, v_heading)), 1.0);
}
vec2 uv_on(int record) {
    // where the eye ray through this fragment meets the record's quad, as uv (outside: < 0 or > 1 in st)
    vec3 c0 = v_offset + turn(texelFetch(samples, ivec2(0, record), 0).xyz, v_heading);
    vec3 e1 = turn(texelFetch(samples, ivec2(1, record), 0).xyz, v_heading) + v_offset - c0;
    vec3 e3 = turn(texelFetch(samples, ivec2(3, record), 0).xyz, v_heading) + v_offset - c0;
    vec3 normal = cross(e1, e3);
    vec3 ray = v_position;  // camera-relative: the eye is at the origin
    float denom = dot(ray, normal);
    if (abs(denom) < 1e-12) return vec2(-1.0);
    vec3 q = ray * (dot(c0, normal) / denom) - c0;
    vec2 st = vec2(dot(q, e1) / dot(e1, e1), dot(q, e3) / dot(e3, e3));
    if (any(lessThan(st, vec2(0.0))) || any(greaterThan(st, vec2(1.0)))) return vec2(-1.0);
    vec4 rect = texelFetch(samples, ivec2(4, record), 0);
    return mix(rect.xy, rect.zw, st);
}
void main() {
    float towards_eye;
    vec4 result;
    if (blend) {
        result = vec4(0.0);
        float depth_sum = 0.0;
        for (int k = 0; k < 4; ++k) {
            float w = v_blend_weights[k];
            if (w <= 0.0) continue;
            int record = v_blend_records[k];
            vec2 uv = record == v_record ? v_uv : uv_on(record);
            if (uv.x < 0.0) continue;
            float d;
            vec4 c = sample_colour(record, uv, d);
            result += w * c;  // colours blended after the palette and the light
            depth_sum += w * c.a * d;
        }
        if (result.a < 0.5) discard;
        towards_eye = depth_sum / result.a;
        result = vec4(result.rgb / result.a, 1.0);
    } else {
        result = sample_colour(v_record, v_uv, towards_eye);
        if (result.a == 0.0) discard;
    }
    colour = result;
    if (per_pixel_depth) {
        vec3 surface = v_position + turn(texelFetch(samples, ivec2(5, v_record), 0).xyz, v_heading) * towards_eye;
        vec4 clip = view_proj * vec4(surface, 1.0);
        gl_FragDepth = clamp(clip.z / clip.w * 0.5 + 0.5, 0.0, 1.0);
    } else {
        gl_FragDepth = gl_FragCoord.z;
    }
}
"""

POLYGON_VERTEX = """
#version 330
uniform mat4 view_proj;
in vec3 in_position;
in vec3 in_normal;
in vec3 in_albedo;
in float in_region;
in vec4 in_instance_a;
in vec4 in_instance_b;
out vec3 v_normal;
out vec3 v_albedo;
flat out int v_region;
flat out int v_palette;
""" + TURN_GLSL + """
void main() {
    v_normal = turn(in_normal, in_instance_a.w);
    v_albedo = in_albedo;
    v_region = int(in_region + 0.5);
    v_palette = int(in_instance_b.y + 0.5);
    gl_Position = view_proj * vec4(in_instance_a.xyz + turn(in_position, in_instance_a.w), 1.0);
}
"""

POLYGON_FRAGMENT = """
#version 330
uniform sampler2D palettes;
in vec3 v_normal;
in vec3 v_albedo;
flat in int v_region;
flat in int v_palette;
out vec4 colour;
""" + LIGHT_GLSL + """
void main() {
    vec3 base = v_albedo * texelFetch(palettes, ivec2(v_region, v_palette), 0).rgb;
    colour = vec4(shade(base, v_normal), 1.0);
}
"""


def sample_table(db: ImpostorDatabase) -> np.ndarray:
    """(N, 7, 4) float32 texels per record: corners 0-3 (xyz, 0), uv rect, (normal, page), (mirrored, depth, 0, 0)."""
    n = db.count
    table = np.zeros((n, 7, 4), np.float32)
    table[:, :4, :3] = db.corners
    table[:, 4] = db.uv
    table[:, 5, :3] = db.normal
    table[:, 5, 3] = np.maximum(db.page, 0)
    table[:, 6, 0] = db.mirrored
    table[:, 6, 1] = db.plane_depth
    return table


class CrowdGPU:
    """GPU state of one template: pages, sample table, palettes, keyframe meshes, and both programs."""

    def __init__(self, ctx: moderngl.Context, db: ImpostorDatabase, model: CharacterModel, palettes: np.ndarray,
                 capacity: int = 1024) -> None:
        self.ctx, self.db = ctx, db
        width = max(p.shape[1] for p in db.albedo_pages)
        height = max(p.shape[0] for p in db.albedo_pages)
        layers = len(db.albedo_pages)
        self.pages = []
        for images in (db.albedo_pages, db.normal_pages):
            stack = np.zeros((layers, height, width, 4), np.uint8)
            for i, image in enumerate(images):
                stack[i, : image.shape[0], : image.shape[1]] = image
            tex = ctx.texture_array((width, height, layers), 4, stack.tobytes())
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)  # region ids must not be interpolated
            self.pages.append(tex)
        # uv were normalised to each page's own size: rescale to the texture array's common size
        table = sample_table(db)
        sizes = np.array([p.shape[1::-1] for p in db.albedo_pages], np.float32)[np.maximum(db.page, 0)]  # (N, 2) w, h
        table[:, 4] *= np.tile(sizes / np.array([width, height], np.float32), 2)
        self.samples = ctx.texture((7, db.count), 4, table.tobytes(), dtype="f4")
        self.samples.filter = (moderngl.NEAREST, moderngl.NEAREST)
        palettes = np.asarray(palettes, np.float32)
        rgba = np.concatenate([palettes, np.ones((*palettes.shape[:2], 1), np.float32)], axis=2)
        self.palettes = ctx.texture((palettes.shape[1], palettes.shape[0]), 4,
                                    (np.clip(rgba, 0, 1) * 255 + 0.5).astype(np.uint8).tobytes())
        self.palettes.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.impostor_program = ctx.program(vertex_shader=IMPOSTOR_VERTEX, fragment_shader=IMPOSTOR_FRAGMENT)
        self.polygon_program = ctx.program(vertex_shader=POLYGON_VERTEX, fragment_shader=POLYGON_FRAGMENT)
        self.capacity = 0
        self.instances = None
        self._reserve(capacity)
        self.keyframe_buffers = []
        shared = np.concatenate([model.albedo, model.region[:, None].astype(np.float32)], axis=1).astype(np.float32)
        self.shared = ctx.buffer(shared.tobytes())
        self.index = ctx.buffer(model.faces.astype(np.uint32).tobytes())
        for k in db.params["kept_keyframes"]:
            data = np.concatenate([model.vertices[k], model.normals[k]], axis=1).astype(np.float32)
            self.keyframe_buffers.append(ctx.buffer(data.tobytes()))
        self._polygon_vaos = None

    def _reserve(self, count: int) -> None:
        """Instance buffer and the VAOs reading it, grown (doubling) when a frame needs more."""
        if count <= self.capacity:
            return
        self.capacity = max(count, 2 * self.capacity, 1024)
        if self.instances is not None:
            self.instances.release()
            self.impostor_vao.release()
        self.instances = self.ctx.buffer(reserve=self.capacity * INSTANCE_FLOATS * 4, dynamic=True)
        self.impostor_vao = self.ctx.vertex_array(
            self.impostor_program, [(self.instances, "4f 4f/i", "in_instance_a", "in_instance_b")])
        self._polygon_vaos = None

    def _polygon_vao(self, frame: int) -> moderngl.VertexArray:
        if self._polygon_vaos is None:
            self._polygon_vaos = [
                self.ctx.vertex_array(self.polygon_program, [
                    (vbo, "3f 3f", "in_position", "in_normal"),
                    (self.shared, "3f 1f", "in_albedo", "in_region"),
                    (self.instances, "4f 4f/i", "in_instance_a", "in_instance_b"),
                ], index_buffer=self.index)
                for vbo in self.keyframe_buffers
            ]
        return self._polygon_vaos[frame]

    def draw_impostors(self, instances: np.ndarray, camera: Camera, light: Sunlight, per_pixel_depth: bool,
                       blend: bool = False) -> None:
        """Draw impostor instance rows (m, 8) float32 in one instanced call (``blend``: lat-long layouts only)."""
        if len(instances) == 0:
            return
        self._reserve(len(instances))
        self.instances.write(np.ascontiguousarray(instances, np.float32).tobytes())
        program = self.impostor_program
        program["view_proj"].write(gl_bytes(camera.view_proj_rel()))
        program["per_pixel_depth"].value = bool(per_pixel_depth)
        program["template_radius"].value = float(self.db.radius)
        layout = self.db.layout
        latlong = layout.kind == "latlong"
        program["blend"].value = bool(blend and latlong)
        program["rings"].value = (int(layout.azimuths), int(layout.elevations)) if latlong else (0, 0)
        program["centre_y"].value = float(self.db.centre[1])
        light.apply(program)
        for unit, (name, tex) in enumerate((("albedo_pages", self.pages[0]), ("normal_pages", self.pages[1]),
                                            ("samples", self.samples), ("palettes", self.palettes))):
            tex.use(unit)
            program[name].value = unit
        self.impostor_vao.render(moderngl.TRIANGLE_STRIP, vertices=4, instances=len(instances))

    def draw_polygons(self, instances: np.ndarray, frame_starts: np.ndarray, camera: Camera, light: Sunlight) -> None:
        """Draw polygon instance rows grouped by keyframe (``frame_starts``)."""
        if len(instances) == 0:
            return
        program = self.polygon_program
        program["view_proj"].write(gl_bytes(camera.view_proj_rel()))
        light.apply(program)
        self.palettes.use(3)
        program["palettes"].value = 3
        self._reserve(len(instances))
        for frame in range(len(frame_starts) - 1):
            lo, hi = int(frame_starts[frame]), int(frame_starts[frame + 1])
            if hi > lo:
                self.instances.write(np.ascontiguousarray(instances[lo:hi], np.float32).tobytes())
                self._polygon_vao(frame).render(moderngl.TRIANGLES, instances=hi - lo)

    def release(self) -> None:
        for obj in (*self.pages, self.samples, self.palettes, self.instances, self.impostor_vao, self.shared,
                    self.index, *self.keyframe_buffers, self.impostor_program, self.polygon_program):
            obj.release()
        for vao in self._polygon_vaos or []:
            vao.release()
