"""GPU side of the shadows: the shadow height map as a texture, the sun's shadow-map cascades, their uniforms.

:class:`ShadowSettings` (a resource) holds the mode and the map options.
:class:`ShadowGPU` (a resource) uploads the ShadowHeightMap when it was
rebuilt (R32F, nearest) and owns the cascades: one depth texture and
framebuffer each, drawn by the shadow caster pass through a View
(``sun0``, ``sun1``, ...) whose OrthoCamera :func:`fit_cascades` places
every frame:

- the drawing camera's frustum is split at ``split_lambda`` between
  logarithmic and even splits, from its near plane to the farthest receiver;
- each slice's bounding box is cut to the receivers' box (the crowd, plus
  a body's shadow length; in ``shadowmap`` mode also the city, which then
  receives from the maps) and seen from the sun: the camera covers it, its
  centre snapped to whole texels (no shimmering as the camera moves), and
  reaches back towards the sun to the top of the city, so every caster in
  front of the box is in the map;
- a cascade draws into as many texels of its map as its slice needs: a
  texel on the ground, stretched by 1 / sin(elevation) along the sun, no
  larger than the camera's pixel at the slice's nearest receiver (in steps
  of 64, at most ``map_size``): far slices and high views fill fewer
  texels, which on a software rasteriser is most of a cascade's cost;
- a cascade whose slice holds no receiver is switched off.

:meth:`ShadowGPU.light` wraps the view's light (Sunlight or the lighting
plugin's SceneLight) so ``apply(program)`` also sets ``shadows.glsl``'s
uniforms: the height map's eye-relative rectangle, each cascade's matrix
from camera-relative points to its map, its split, normal offset and depth
bias.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import moderngl
import numpy as np

from engine.city.shadow_height import ShadowHeightMap
from engine.errors import InvalidValueError
from engine.render.crowd_gpu import set_uniforms
from engine.render.frame import RenderTarget
from engine.render.lighting import UNITS, ProgramLight
from engine.render.view import Camera, OrthoCamera

MODES = ("none", "thesis", "shadowmap", "hybrid")
MAX_CASCADES = 3  # shadows.glsl
NDC_TO_TEXTURE = np.array([[0.5, 0, 0, 0.5], [0, 0.5, 0, 0.5], [0, 0, 0.5, 0.5], [0, 0, 0, 1.0]])
DEPTH_BIAS_M = 0.04  # m of depth bias in every cascade, besides the normal offset of 1.5 texels


@dataclass
class ShadowSettings:
    """How shadows are made (a resource); see game/options.py --shadows for what each mode draws."""

    mode: str = "hybrid"
    map_size: int = 2048  # texels a side of each cascade
    cascades: int = 2  # 1..3
    split_lambda: float = 0.8  # 1: logarithmic splits, 0: even
    polygon_casters: bool = False  # near agents cast as polygons (the accuracy reference); else impostors
    fake_strength: float = 1.0  # scale of the fake ground shadows' darkness (1: the sun's share of the light)
    enabled: bool = True  # the window's key: off draws no shadow (the mode's systems stay, idle)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise InvalidValueError(f"shadow mode must be one of {MODES}, got {self.mode!r}")
        if not (isinstance(self.cascades, int) and 1 <= self.cascades <= MAX_CASCADES):
            raise InvalidValueError(f"shadow cascades must be 1..{MAX_CASCADES}, got {self.cascades!r}")
        if not (isinstance(self.map_size, int) and 16 <= self.map_size <= 8192):
            raise InvalidValueError(f"shadow map size must be 16..8192 texels, got {self.map_size!r}")
        if not (math.isfinite(self.split_lambda) and 0.0 <= self.split_lambda <= 1.0):
            raise InvalidValueError(f"split lambda must be within 0..1, got {self.split_lambda}")
        if not (math.isfinite(self.fake_strength) and 0.0 <= self.fake_strength <= 1.0):
            raise InvalidValueError(f"fake shadow strength must be within 0..1, got {self.fake_strength}")

    @property
    def height_map(self) -> bool:
        """The shadow height map: the buildings on the crowd and the city (thesis, hybrid)."""
        return self.mode in ("thesis", "hybrid")

    @property
    def shadow_maps(self) -> bool:
        return self.mode in ("shadowmap", "hybrid")

    @property
    def fake(self) -> bool:
        return self.mode == "thesis"

    @property
    def city_casts(self) -> bool:
        """The city is drawn into the shadow maps (shadowmap mode; hybrid takes the buildings from the height map)."""
        return self.mode == "shadowmap"


@dataclass
class Cascade:
    """One shadow map: its camera (None while off), the view depth it serves up to, its depth texture."""

    texture: moderngl.Texture
    framebuffer: moderngl.Framebuffer
    target: RenderTarget
    camera: OrthoCamera | None = None
    split: float = -1.0

    @property
    def texel(self) -> float:
        """Metres per texel across the sun's view (0 while off)."""
        return 0.0 if self.camera is None else 2.0 * self.camera.half_height / self.camera.height


def light_basis(sun: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(right, up, forward) of a view looking along -sun; up is +Y's share, or -Z with the sun overhead."""
    forward = -np.asarray(sun, np.float64) / np.linalg.norm(sun)
    helper = np.array([0.0, 1.0, 0.0]) if abs(forward[1]) < 0.99 else np.array([0.0, 0.0, -1.0])
    right = np.cross(forward, helper)
    right /= np.linalg.norm(right)
    return right, np.cross(right, forward), forward


def frustum_corners(camera: Camera, near: float, far: float) -> np.ndarray:
    """World corners (8, 3) float64 of the camera's view volume between view depths ``near`` and ``far``."""
    view = camera.view_rel()
    right, up, forward = view[0, :3], view[1, :3], -view[2, :3]
    corners = []
    for d in (near, far):
        if camera.orthographic:
            hy = camera.half_height
        else:
            hy = d * math.tan(camera.fovy / 2.0)
        hx = hy * camera.aspect
        for sx in (-1, 1):
            for sy in (-1, 1):
                corners.append(camera.eye + forward * d + right * (sx * hx) + up * (sy * hy))
    return np.array(corners)


def splits(near: float, far: float, count: int, blend: float) -> np.ndarray:
    """View depths (count + 1,) of the cascades' slices: ``blend`` between logarithmic and even splits."""
    k = np.arange(count + 1) / count
    near = max(near, 1e-3)
    far = max(far, near * 1.001)
    return blend * near * (far / near) ** k + (1.0 - blend) * (near + (far - near) * k)


def fit_cascades(camera: Camera, sun: np.ndarray, receivers: np.ndarray | None, caster_top: float, size: int,
                 count: int, blend: float) -> list[tuple[OrthoCamera | None, float]]:
    """(camera or None, split depth) per cascade (see the module docstring).

    receivers : (2, 3) world box (min, max) of what receives shadows, or None
    (nothing: every cascade off); caster_top : the highest caster's y, m.
    """
    if receivers is None:
        return [(None, -1.0)] * count
    lo, hi = np.asarray(receivers, np.float64)
    box_corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    forward_c = camera.direction()
    depths = (box_corners - camera.eye) @ forward_c
    far = min(camera.far, float(depths.max()))
    near = max(camera.near, float(depths.min()), 0.05)
    if far <= near:
        return [(None, -1.0)] * count
    right, up, forward = light_basis(sun)
    cuts = splits(near, far, count, blend)
    out = []
    for k in range(count):
        slab = frustum_corners(camera, cuts[k], cuts[k + 1])
        cut_lo, cut_hi = np.maximum(slab.min(axis=0), lo), np.minimum(slab.max(axis=0), hi)
        if (cut_hi < cut_lo).any():
            out.append((None, float(cuts[k + 1])))
            continue
        corners = np.array([[x, y, z] for x in (cut_lo[0], cut_hi[0]) for y in (cut_lo[1], cut_hi[1])
                            for z in (cut_lo[2], cut_hi[2])])
        u, v, w = corners @ right, corners @ up, corners @ forward
        half = 0.5 * max(u.max() - u.min(), v.max() - v.min()) * 1.02 + 0.5
        nearest = max(float(cuts[k]), float(((corners - camera.eye) @ forward_c).min()))
        # a texel lies on the ground stretched 1 / sin(elevation) along the sun: finer by that much
        texels = used_texels(2.0 * half, pixel_footprint(camera, nearest) * max(-forward[1], 0.1), size)
        texel = 2.0 * half / texels
        uc = math.floor(0.5 * (u.max() + u.min()) / texel) * texel  # whole texels: a stable map
        vc = math.floor(0.5 * (v.max() + v.min()) / texel) * texel
        climb = max(caster_top - cut_lo[1], 0.0) + 1.0
        back = climb / max(-forward[1], 1e-3)  # towards the sun up to the casters' top
        back = min(back, 4.0 * float(np.linalg.norm(hi - lo)) + 10.0)
        start = float(w.min()) - back
        eye = uc * right + vc * up + start * forward
        last = k == count - 1  # the farthest receivers sit on the last split: it must not cut them off
        out.append((OrthoCamera(eye=eye, target=eye + forward, up=up, half_height=half, width=texels, height=texels,
                                near=0.0, far=float(w.max()) - start + 1.0), math.inf if last else float(cuts[k + 1])))
    return out


def pixel_footprint(camera: Camera, depth: float) -> float:
    """Metres one of the camera's pixels spans at view depth ``depth``."""
    if camera.orthographic:
        return 2.0 * camera.half_height / camera.height
    return 2.0 * max(depth, 1e-3) * math.tan(camera.fovy / 2.0) / camera.height


def used_texels(extent: float, footprint: float, size: int) -> int:
    """Texels a side a cascade of ``extent`` m uses: texels of ``footprint`` m (what the camera's pixel needs at
    the slice's nearest receiver), at most ``size``, in steps of 64 (at least 64)."""
    wanted = math.ceil(extent / max(footprint, 1e-6) / 64.0) * 64
    return int(min(size, max(64, wanted)))


class ShadowGPU:
    """Textures and cascades of the shadows (see the module docstring)."""

    def __init__(self, ctx: moderngl.Context, settings: ShadowSettings) -> None:
        self.ctx, self.settings = ctx, settings
        self.heights: moderngl.Texture | None = None
        self.size = settings.map_size
        self.height_map: ShadowHeightMap | None = None
        self.cascades: list[Cascade] = []
        if settings.shadow_maps:
            for _ in range(settings.cascades):
                texture = ctx.depth_texture((settings.map_size, settings.map_size))
                texture.compare_func = "<="
                texture.filter = (moderngl.LINEAR, moderngl.LINEAR)  # with compare: 2 x 2 hardware PCF
                texture.repeat_x = texture.repeat_y = False
                framebuffer = ctx.framebuffer(depth_attachment=texture)
                self.cascades.append(Cascade(texture, framebuffer, RenderTarget(ctx, settings.map_size,
                                                                                settings.map_size, framebuffer)))

    def upload(self, height_map: ShadowHeightMap | None) -> None:
        """The shadow height map's texture, when it is new."""
        if height_map is None or height_map is self.height_map:
            return
        nz, nx = height_map.shape
        if self.heights is not None and self.heights.size == (nx, nz):
            self.heights.write(height_map.heights.tobytes())
        else:
            if self.heights is not None:
                self.heights.release()
            self.heights = self.ctx.texture((nx, nz), 1, height_map.heights.tobytes(), dtype="f4")
            self.heights.filter = (moderngl.NEAREST, moderngl.NEAREST)
            self.heights.repeat_x = self.heights.repeat_y = False
        self.height_map = height_map

    def light(self, base: ProgramLight, camera: Camera) -> "ShadowLight":
        return ShadowLight(self, base, camera)

    def release(self) -> None:
        for obj in (self.heights, *(t for c in self.cascades for t in (c.framebuffer, c.texture))):
            if obj is not None:
                obj.release()
        self.heights, self.cascades = None, []


def cascade_matrix(cascade_camera: OrthoCamera, eye: np.ndarray, size: int) -> np.ndarray:
    """(4, 4) from points relative to ``eye`` to the cascade's texture coordinates and depth (float64; the
    translation taken first): x and y within [0, used / size], the corner of the ``size`` texture its
    ``used`` x ``used`` texels (the camera's image size) were drawn into; depth within [0, 1]."""
    translate = np.eye(4)
    translate[:3, 3] = np.asarray(eye, np.float64) - cascade_camera.eye
    corner = np.diag([cascade_camera.width / size, cascade_camera.height / size, 1.0, 1.0])
    return corner @ NDC_TO_TEXTURE @ cascade_camera.view_proj_rel() @ translate


@dataclass
class ShadowLight:
    """A view's light with the shadows on: ``apply(program)`` sets the base light, then shadows.glsl's uniforms."""

    gpu: ShadowGPU
    base: ProgramLight
    camera: Camera

    def switches(self) -> dict[str, bool]:
        gpu = self.gpu
        on = bool(gpu.settings.enabled)
        return {**self.base.switches(),
                "shadow_heights_on": on and bool(gpu.settings.height_map) and gpu.height_map is not None
                and gpu.heights is not None,
                "shadow_map_on": on and any(c.camera is not None for c in gpu.cascades)}

    def apply(self, program) -> None:
        self.base.apply(program)
        gpu, eye = self.gpu, self.camera.eye
        switches = self.switches()
        m = gpu.height_map
        if switches["shadow_heights_on"]:
            nz, nx = m.shape
            set_uniforms(program, {"shadow_heights_on": True, "shadow_cell": float(m.cell),
                                   "eye_height": float(eye[1]),
                                   "shadow_rect": (float(m.x0 - eye[0]), float(m.z0 - eye[2]),
                                                   1.0 / (nx * m.cell), 1.0 / (nz * m.cell))})
            self._bind(program, "shadow_heights", gpu.heights)
        if not switches["shadow_map_on"]:
            return
        matrices = np.zeros((MAX_CASCADES, 4, 4), np.float32)
        split = np.full(MAX_CASCADES, -1.0, np.float32)  # inf for the last: float32 keeps it
        offset, bias = np.zeros(MAX_CASCADES, np.float32), np.zeros(MAX_CASCADES, np.float32)
        extent = np.zeros(MAX_CASCADES, np.float32)
        for k, c in enumerate(gpu.cascades):
            if c.camera is None:
                continue
            matrices[k] = cascade_matrix(c.camera, eye, gpu.size).T  # column-major for GL
            extent[k] = c.camera.height / gpu.size
            split[k], offset[k] = c.split, 1.5 * c.texel
            bias[k] = DEPTH_BIAS_M / (c.camera.far - c.camera.near)
            self._bind(program, f"sun_shadow{k}", c.texture)
        set_uniforms(program, {"shadow_map_on": True, "shadow_cascades": len(gpu.cascades),
                               "shadow_view_forward": tuple(float(v) for v in self.camera.direction())})
        for name, values in (("sun_shadow_matrix", matrices), ("sun_shadow_split", split),
                             ("sun_shadow_offset", offset), ("sun_shadow_bias", bias),
                             ("sun_shadow_extent", extent)):
            if name in program:
                program[name].write(values.tobytes())

    @staticmethod
    def _bind(program, name: str, texture) -> None:
        if name in program:
            texture.use(UNITS[name])
            program[name].value = UNITS[name]
