"""GPU side of the lighting plugin: the ambient map and the light-index grid as textures, and their uniforms.

:class:`LightingGPU` (a resource the lighting plugin inserts when the
world renders) uploads the AmbientMap once (R32F, linear filtered) and the
LightGrid whenever it was rebinned (into the same textures while their
sizes fit, as with lanterns that move every frame): the light table (RGBA32F, the 16
floats of ``PointLights.packed`` as 4 texels a light, 256 lights a row),
the tiles (RG32I: first index and count per grid cell) and the index list
(R32I, 4096 a row; the lights of infinite range after the binned ones).
:meth:`LightingGPU.light` gives the object the draw calls hand to every
program (``apply(program)``): the sun's uniforms, the lighting switches of
:class:`LightingSettings`, and the textures and the eye-relative origins
of the maps (float64 on the CPU, so the shaders work in camera-relative
float32 far from the world origin).
"""

from __future__ import annotations

from dataclasses import dataclass

import moderngl
import numpy as np

from engine.city.sky_view import AmbientMap
from engine.errors import InvalidValueError
from engine.render.crowd_gpu import set_uniforms
from engine.render.light_grid import LightGrid
from engine.render.lighting import UNITS, Sunlight

LIGHTS_PER_ROW, INDICES_PER_ROW = 256, 4096


@dataclass
class LightingSettings:
    """Lighting switches (a resource): the window's keys and the benchmark flip them between frames."""

    lamps: bool = True  # point lights on the crowd and the city
    per_pixel: bool = True  # the key light per pixel from the baked normals; False: the thesis' flat intensity
    specular: bool = False  # the key light's Ks (N.H)^n, per pixel
    shininess: float = 3.0  # n (the thesis: 3)
    specular_strength: float = 0.3  # Ks
    ambient_map: bool = True  # scale the sky ambient by the sky-view factor
    city: bool = True  # light the city's surfaces too (the sky map and the lamps, per fragment)
    polygon_lamps_per_fragment: bool = False  # near polygons lit per fragment by every light (the reference)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.shininess) and self.shininess > 0):
            raise InvalidValueError(f"specular shininess must be > 0, got {self.shininess}")
        if not (np.isfinite(self.specular_strength) and self.specular_strength >= 0):
            raise InvalidValueError(f"specular strength must be >= 0, got {self.specular_strength}")


def _rows(flat: np.ndarray, per_row: int) -> tuple[tuple[int, int], np.ndarray]:
    """``flat`` ((k, components)) laid out ``per_row`` items a row, zero-padded: (texture size, data)."""
    rows = max(1, -(-len(flat) // per_row))
    data = np.zeros((rows * per_row, flat.shape[1]), flat.dtype)
    data[: len(flat)] = flat
    return (per_row, rows), data


class LightingGPU:
    """Textures of the ambient map and the light grid (see the module docstring)."""

    def __init__(self, ctx: moderngl.Context) -> None:
        self.ctx = ctx
        self.sky: moderngl.Texture | None = None
        self.ambient: AmbientMap | None = None
        self.grid: tuple[moderngl.Texture, moderngl.Texture, moderngl.Texture] | None = None
        self.grid_key: tuple[int, int] | None = None
        self.bins = None
        self.max_tile = 0  # the most lights in one tile (the city evaluates at most MAX_TILE_LIGHTS = 256)

    def upload(self, ambient: AmbientMap | None, grid: LightGrid | None) -> None:
        """Upload what changed since the last call."""
        if ambient is not None and ambient is not self.ambient:
            if self.sky is not None:
                self.sky.release()
            nz, nx = ambient.shape
            self.sky = self.ctx.texture((nx, nz), 1, ambient.values.tobytes(), dtype="f4")
            self.sky.filter = (moderngl.LINEAR, moderngl.LINEAR)
            self.sky.repeat_x = self.sky.repeat_y = False
            self.ambient = ambient
        if grid is not None and (grid.version, grid.lights_id) != self.grid_key:
            bins = grid.bins
            tiles = np.stack([bins.starts[:-1], np.diff(bins.starts)], axis=1).astype(np.int32)
            indices = np.concatenate([bins.binned, bins.unbounded]).astype(np.int32).reshape(-1, 1)
            layouts = (_rows(bins.packed.reshape(-1, 4), 4 * LIGHTS_PER_ROW), ((bins.nx, bins.nz), tiles),
                       _rows(indices, INDICES_PER_ROW))
            old = self.grid or (None, None, None)
            self.grid = tuple(self._fill(texture, size, data, dtype)
                              for texture, (size, data), dtype in zip(old, layouts, ("f4", "i4", "i4")))
            self.grid_key, self.bins = (grid.version, grid.lights_id), bins
            self.max_tile = int(tiles[:, 1].max(initial=0))

    def _fill(self, texture: moderngl.Texture | None, size: tuple[int, int], data: np.ndarray,
              dtype: str) -> moderngl.Texture:
        """``texture`` written with ``data`` when its size and format still fit (lights that move are rebinned every
        frame), else a new one in its place."""
        components = data.shape[-1]
        data = np.ascontiguousarray(data)
        if texture is not None and texture.size == size and texture.components == components:
            texture.write(data.tobytes())
            return texture
        if texture is not None:
            texture.release()
        texture = self.ctx.texture(size, components, data.tobytes(), dtype=dtype)
        texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
        return texture

    def light(self, sun: Sunlight, settings: LightingSettings, eye: np.ndarray) -> "SceneLight":
        return SceneLight(self, sun, settings, np.asarray(eye, np.float64))

    def release(self) -> None:
        for texture in (self.sky, *(self.grid or ())):
            if texture is not None:
                texture.release()
        self.sky, self.grid, self.grid_key = None, None, None


@dataclass
class SceneLight:
    """Everything a program needs to light one view: ``apply(program)`` sets it (absent uniforms skipped)."""

    gpu: LightingGPU
    sun: Sunlight
    settings: LightingSettings
    eye: np.ndarray

    def switches(self) -> dict[str, bool]:
        s, gpu = self.settings, self.gpu
        return {**self.sun.switches(), "sky_on": bool(s.ambient_map and gpu.sky is not None),
                "lamps_on": bool(s.lamps and gpu.grid is not None), "per_pixel_lamps": bool(s.per_pixel),
                "lamp_specular": bool(s.specular), "lamps_per_fragment": bool(s.polygon_lamps_per_fragment),
                "city_lit": bool(s.city)}

    def apply(self, program) -> None:
        self.sun.apply(program)
        s, gpu = self.settings, self.gpu
        switches = self.switches()
        sky_on, lamps_on = switches["sky_on"], switches["lamps_on"]
        set_uniforms(program, {**switches, "lamp_shininess": float(s.shininess),
                               "lamp_specular_strength": float(s.specular_strength)})
        if sky_on:
            m = gpu.ambient
            nz, nx = m.shape
            set_uniforms(program, {"sky_rect": (float(m.x0 - self.eye[0]), float(m.z0 - self.eye[2]),
                                                1.0 / (nx * m.cell), 1.0 / (nz * m.cell)),
                                   "sky_cell": float(m.cell)})
            self._bind(program, "sky_map", gpu.sky)
        if lamps_on:
            b = gpu.bins
            set_uniforms(program, {"lamp_origin": tuple(float(v) for v in b.origin - self.eye),
                                   "lamp_grid": (float(b.x0), float(b.z0), float(b.cell), 0.0),
                                   "lamp_grid_size": (int(b.nx), int(b.nz)),
                                   "lamp_unbounded": (len(b.binned), len(b.unbounded))})
            for name, texture in zip(("lamp_table", "lamp_tiles", "lamp_list"), gpu.grid):
                self._bind(program, name, texture)

    @staticmethod
    def _bind(program, name: str, texture) -> None:
        if name in program:
            texture.use(UNITS[name])
            program[name].value = UNITS[name]
