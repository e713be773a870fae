"""Drawing the crowd: impostors in one instanced pass, near agents as instanced polygons.

Impostors: all atlas pages live in one texture array and the sample table
(quad corners, UV rectangle, mirror flag) in a float texture, so a single
instanced draw covers every visible impostor of a view (instances arrive
grouped by page for texture locality). The shaders are
``engine/render/shaders/impostor.{vert,frag}`` and ``polygon.{vert,frag}``;
their instance inputs come from the world's :class:`InstanceLayout`, the
blend function from the view layout, and plugins' code from the
:class:`ShaderHooks`. Programs and VAOs are built at the first draw (after
every plugin has declared its attributes and hooks) and rebuilt only if
those change.

Polygons: each keyframe mesh is drawn instanced for the agents in that
keyframe, with the same palette and light.
"""

from __future__ import annotations

import moderngl
import numpy as np

from engine.camera import gl_bytes
from engine.errors import InvalidValueError
from engine.gl import buffer_layout
from engine.impostor.database import ImpostorDatabase
from engine.impostor.lod import LEVELS, build_levels
from engine.render.atlas_formats import AtlasArrays, AtlasFormat, array_uv, resolve_format, upload_pages
from engine.render.crowd import CrowdTemplate
from engine.render.instances import InstanceLayout
from engine.render.lighting import ProgramLight
from engine.render.shader_library import ProgramVariants, ShaderHooks
from engine.render.view import Camera

SAMPLE_TEXELS = ("corner0", "corner1", "corner2", "corner3", "uv_rect", "normal_page", "mirrored_depth",
                 "corner_depths") + tuple(f"{k}_lod{level}" for level in range(1, LEVELS + 1) for k in ("uv_rect", "page"))


SAMPLE_ROW = 256  # records per row of the sample table texture: 14 x 256 texels wide, any crowd within its height


def sample_table_glsl() -> str:
    """The sample table's shape for impostor_common.glsl's ``sample_texel``."""
    return f"const int SAMPLE_TEXELS = {len(SAMPLE_TEXELS)};\nconst int SAMPLE_ROW = {SAMPLE_ROW};"


def sample_table(db: ImpostorDatabase) -> np.ndarray:
    """(N, len(SAMPLE_TEXELS), 4) float32 texels per record, in the order of SAMPLE_TEXELS (read by texelFetch).

    The uv rectangles are normalised to each page's own size (the caller
    rescales them to the texture arrays); the level texels are left zero.
    Texel 6 also carries the template's radius and centre height (z, w), so
    templates of one crowd keep their own (engine/render/templates.py).
    """
    n = db.count
    table = np.zeros((n, len(SAMPLE_TEXELS), 4), np.float32)
    table[:, :4, :3] = db.corners
    table[:, 4] = db.uv
    table[:, 5, :3] = db.normal
    table[:, 5, 3] = np.maximum(db.page, 0)
    table[:, 6, 0] = db.mirrored
    table[:, 6, 1] = db.plane_depth
    table[:, 6, 2] = db.radius
    table[:, 6, 3] = db.centre[1]
    table[:, 7] = db.corner_depths()  # projective uv on tilted (PCA) quads
    return table


def set_uniforms(program: moderngl.Program, values: dict[str, object]) -> None:
    """Set the uniforms the program has (the GLSL compiler drops the ones a variant does not use)."""
    for name, value in values.items():
        if name in program:
            program[name].value = value


def set_view_uniforms(program: moderngl.Program, camera: Camera) -> None:
    """view_proj (camera-relative) and, where the program has them, the orthographic flag and view direction."""
    program["view_proj"].write(gl_bytes(camera.view_proj_rel()))
    set_uniforms(program, {"orthographic": bool(camera.orthographic),
                           "view_forward": tuple(float(c) for c in camera.direction())})


class CrowdGPU:
    """GPU state of the crowd's templates: pages, sample table, palettes, keyframe meshes, and both programs."""

    def __init__(self, ctx: moderngl.Context, template: CrowdTemplate, instance_layout: InstanceLayout | None = None,
                 hooks: ShaderHooks | None = None, capacity: int = 1024, atlas: str = "auto") -> None:
        self.ctx, self.db = ctx, template.db
        self.asked = atlas  # the setting, "auto" included; ``format`` is what it resolved to
        self.format = self._resolve(atlas, [])
        self.instance_layout = instance_layout or InstanceLayout()
        self.hooks = hooks or ShaderHooks()
        self.table = np.concatenate([sample_table(m.db) for m in template.members])  # each with its own sphere
        rows = -(-self.db.count // SAMPLE_ROW)
        if rows > ctx.info["GL_MAX_TEXTURE_SIZE"]:
            raise InvalidValueError(f"{self.db.count} impostor records need a sample table {rows} texels tall; "
                                    f"this GL takes {ctx.info['GL_MAX_TEXTURE_SIZE']} (fewer templates or views)")
        self.samples = ctx.texture((len(SAMPLE_TEXELS) * SAMPLE_ROW, rows), 4, dtype="f4")
        self.samples.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.atlas: AtlasArrays | None = None  # every loaded level's pages as layers, in ``format``
        self.levels: list = []  # the LodLevels loaded beside level 0 (ensure_levels)
        self.load_pages([])
        palettes = np.asarray(template.palettes, np.float32)
        rgba = np.concatenate([palettes, np.ones((*palettes.shape[:2], 1), np.float32)], axis=2)
        self.palettes = ctx.texture((palettes.shape[1], palettes.shape[0]), 4,
                                    (np.clip(rgba, 0, 1) * 255 + 0.5).astype(np.uint8).tobytes())
        self.palettes.filter = (moderngl.NEAREST, moderngl.NEAREST)
        # per (mesh level, template), in the DrawList's group order: (shared attributes, index, [keyframe buffers])
        self.meshes = []
        for level in range(template.mesh_levels):
            for member in template.members:
                mesh = member.meshes[level]
                shared = np.concatenate([mesh.albedo, mesh.region[:, None].astype(np.float32)], axis=1)
                frames = [ctx.buffer(np.concatenate([mesh.vertices[k], mesh.normals[k]], axis=1)
                                     .astype(np.float32).tobytes()) for k in member.db.params["kept_keyframes"]]
                self.meshes.append((ctx.buffer(shared.astype(np.float32).tobytes()),
                                    ctx.buffer(mesh.faces.astype(np.uint32).tobytes()), frames))
        self.capacity = max(int(capacity), 1)
        self.instances = ctx.buffer(reserve=self.capacity * self.instance_layout.floats * 4, dynamic=True)
        self._built_for = None
        self._programs: list[ProgramVariants] = []

    # -- programs and VAOs, built at the first draw ----------------------
    def _generated(self) -> dict[str, str]:
        layout = self.instance_layout
        return {"instance_inputs": layout.vertex_glsl(), "instance_varyings": layout.fragment_glsl(),
                "layout_blend": self.db.layout.blend_glsl(), "sample_table": sample_table_glsl()}

    def _ensure(self, rows: int) -> None:
        """Instance buffer and program variants for the current instance layout and hooks, and ``rows`` rows."""
        key = (tuple(self.instance_layout.attributes), tuple(self.hooks.hooks))
        grow = rows > self.capacity
        if key == self._built_for and not grow:
            return
        for variants in self._programs:
            variants.clear()
        if grow:
            self.capacity = max(rows, 2 * self.capacity)
        self.instances.release()  # a new size, or a new row width from the layout
        self.instances = self.ctx.buffer(reserve=self.capacity * self.instance_layout.floats * 4, dynamic=True)
        generated = self._generated()
        self.impostors = ProgramVariants(self.ctx, "impostor", "impostor.vert", "impostor.frag",
                                         self._impostor_arrays, generated, self.hooks)
        self.polygons = ProgramVariants(self.ctx, "polygon", "polygon.vert", "polygon.frag", self._polygon_arrays,
                                        generated, self.hooks)
        self._programs = [self.impostors, self.polygons]
        self._built_for = key

    def _impostor_arrays(self, program: moderngl.Program) -> list[moderngl.VertexArray]:
        fmt, names = self.instance_layout.vao_format(program)
        return [self.ctx.vertex_array(program, [(self.instances, fmt, *names)])]

    def _polygon_arrays(self, program: moderngl.Program) -> list[moderngl.VertexArray]:
        """One per (mesh level, template, keyframe), in the DrawList's group order."""
        fmt, names = self.instance_layout.vao_format(program)
        frame_fmt, frame_names = buffer_layout(program, [("3f", "mesh_position"), ("3f", "mesh_normal")])
        shared_fmt, shared_names = buffer_layout(program, [("3f", "mesh_albedo"), ("1f", "mesh_region")])
        return [self.ctx.vertex_array(program, [(vbo, frame_fmt, *frame_names), (shared, shared_fmt, *shared_names),
                                                (self.instances, fmt, *names)], index_buffer=index)
                for shared, index, frames in self.meshes for vbo in frames]

    def load_pages(self, levels: list) -> None:
        """Level 0's pages and those of ``levels`` (LodLevels 1..) as the layers of one albedo and one normal
        texture array, and the sample table's rectangles and pages pointing into them: the shader reads any
        level with one fetch, no branch per level (a branch costs every level's fetch on a SIMD rasteriser).
        Pages are stacked into layers of the largest page's size (atlas_formats.place_pages), stored in
        ``format`` (engine/render/atlas_formats.py)."""
        db = self.db
        albedo = [*db.albedo_pages, *(p for level in levels for p in level.albedo_pages)]
        normal = [*db.normal_pages, *(p for level in levels for p in level.normal_pages)]
        if self.atlas is not None:
            self.atlas.release()
        self.atlas = upload_pages(self.ctx, albedo, normal, self.format)
        placement = self.atlas.placement
        self.table[:, 4] = array_uv(db.uv, db.page, albedo, placement)
        self.table[:, 5, 3] = placement.layer[np.maximum(db.page, 0)]  # every template's pages, merged
        first = len(db.albedo_pages)
        for k, level in enumerate(levels, start=1):
            page = np.where(level.page >= 0, level.page.astype(np.int64) + first, -1)
            self.table[:, 6 + 2 * k] = array_uv(level.uv, page, albedo, placement)
            self.table[:, 7 + 2 * k, 0] = placement.layer[np.maximum(page, 0)]
            first += len(level.albedo_pages)
        wrapped = np.zeros((self.samples.height * SAMPLE_ROW, *self.table.shape[1:]), np.float32)
        wrapped[: len(self.table)] = self.table  # SAMPLE_ROW records to a texture row (sample_texel)
        self.samples.write(wrapped.tobytes())
        self.levels = list(levels)

    def _resolve(self, name: str, levels: list) -> AtlasFormat:
        pages = [*self.db.albedo_pages, *(p for level in levels for p in level.albedo_pages)]
        fmt = resolve_format(name, np.array([p.shape[1::-1] for p in pages]), len(self.db.region_names))
        fmt.check(len(self.db.region_names))
        return fmt

    def set_format(self, name: str) -> None:
        """Store the pages in atlas format ``name`` (or ``auto``) from now on (reloads them, with the levels already
        loaded, when the format changes)."""
        if name == self.asked:
            return
        fmt = self._resolve(name, self.levels)
        self.asked = name
        if fmt != self.format:
            self.format = fmt
            self.load_pages(self.levels)

    def atlas_switches(self) -> dict[str, bool]:
        """The shader switches of the atlas format (atlas.glsl)."""
        return {"separate_ids": self.format.separate_ids}

    def bind_atlas(self, program: moderngl.Program, first_unit: int) -> int:
        """Bind the atlas arrays the program reads from texture unit ``first_unit`` on; the next free unit."""
        unit = first_unit
        set_uniforms(program, {"region_scale": float(self.format.region_scale)})
        for name, texture in (("albedo_pages", self.atlas.albedo), ("normal_pages", self.atlas.normal),
                              ("id_pages", self.atlas.ids)):
            if texture is not None and name in program:
                texture.use(unit)
                program[name].value = unit
                unit += 1
        return unit

    def ensure_levels(self) -> None:
        """Load the pre-filtered texture levels (engine/impostor/lod.py) beside level 0, once (``auto`` chooses
        the format again for the larger atlas)."""
        if not self.levels:
            levels = build_levels(self.db)
            self.format = self._resolve(self.asked, levels)
            self.load_pages(levels)

    def _upload(self, instances: np.ndarray) -> None:
        self.instances.write(np.ascontiguousarray(instances, np.float32).tobytes())

    def draw_impostors(self, instances: np.ndarray, camera: Camera, light: ProgramLight, per_pixel_depth: bool,
                       blend: bool = False, levels: int = 0, depth_only: bool = False,
                       antialias: bool = False) -> None:
        """Draw impostor instance rows (m, lanes) float32 in one instanced call (``levels``: texture levels used;
        ``depth_only``: shadow casters, the silhouette at its depth, no shading)."""
        self._ensure(len(instances))
        if len(instances) == 0:
            return
        if levels > 0:
            self.ensure_levels()
        self._upload(instances)
        program, (vao,) = self.impostors.get({
            **light.switches(), **self.atlas_switches(), "per_pixel_depth": bool(per_pixel_depth), "blend": bool(blend),
            "depth_only": bool(depth_only), "antialias": bool(antialias), "orthographic": bool(camera.orthographic)})
        set_view_uniforms(program, camera)
        set_uniforms(program, {"views": int(self.db.layout.count), **self.db.layout.shader_uniforms()})
        light.apply(program)
        unit = self.bind_atlas(program, 0)
        for name, tex in (("samples", self.samples), ("palettes", self.palettes)):
            if name in program:
                tex.use(unit)
                program[name].value = unit
                unit += 1
        soft = antialias and not depth_only
        if soft:
            self.ctx.enable(moderngl.BLEND)
            self.ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
        vao.render(moderngl.TRIANGLE_STRIP, vertices=4, instances=len(instances))
        if soft:
            self.ctx.disable(moderngl.BLEND)

    def draw_polygons(self, instances: np.ndarray, frame_starts: np.ndarray, camera: Camera,
                      light: ProgramLight) -> None:
        """Draw polygon instance rows grouped by (mesh level, template, keyframe) (``frame_starts``)."""
        self._ensure(len(instances))
        if len(instances) == 0:
            return
        program, vaos = self.polygons.get({**light.switches(), "orthographic": bool(camera.orthographic)})
        set_view_uniforms(program, camera)
        light.apply(program)
        self.palettes.use(3)
        program["palettes"].value = 3
        for frame in range(len(frame_starts) - 1):
            lo, hi = int(frame_starts[frame]), int(frame_starts[frame + 1])
            if hi > lo:
                self._upload(instances[lo:hi])
                vaos[frame].render(moderngl.TRIANGLES, instances=hi - lo)

    def release(self) -> None:
        """Free textures, buffers and VAOs (programs are shared through the library's cache)."""
        buffers = [b for shared, index, frames in self.meshes for b in (shared, index, *frames)]
        for variants in self._programs:
            variants.clear()
        self._programs = []
        self.atlas.release()
        for obj in (self.samples, self.palettes, self.instances, *buffers):
            obj.release()
