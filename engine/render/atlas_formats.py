"""How the atlas pages are stored on the GPU: RGBA8, or block-compressed (BC2, BC3, BC7), region ids kept exact.

Block compression stores each 4 x 4 block in 16 bytes (a quarter of RGBA8)
and interpolates within a block, so the region ids (albedo alpha, region +
1, 0 = empty) need care; each format keeps them exact:

========  ==================================  ==============================  ========
format    albedo (colour, ids)                normal page (normal, depth)     of RGBA8
========  ==================================  ==============================  ========
rgba8     RGBA8, id in alpha                  RGBA8                           100%
bc2       BC2: 4-bit explicit alpha = id      BC3                             25%
          (up to 15 regions, the thesis' DXT3)
bc3       BC3: alpha on the 6-value palette   BC3                             25%
          0, 51, ..., 255 with endpoints 0
          and 255, written by us (up to 5
          regions)
bc7       BC7 colour, ids in a separate R8    BC7                             37.5%
          page (any number of regions)
========  ==================================  ==============================  ========

The shader reads ``region + 1 = round(alpha * region_scale)`` (255, 15 or
5), or the id page where ``separate_ids``. Pages are compressed when they
are loaded, after each empty texel took its block's mean covered colour (so
edge blocks are not pulled towards the black of empty texels): BC2 and BC3
by our numba encoders (engine/render/block_compression.py), BC7 by the GL
driver (Mesa's BPTC encoder, read back; several times slower). The blocks
are uploaded as the texture array's storage with raw GL calls (moderngl's
texture arrays take no compressed formats). Layers are sized to the largest page, rounded up to a multiple of 4 texels, smaller pages stacked
in them (the level pages and the last, partly filled page of each template
share layers). The blocks are kept in the bake cache under a hash of
the pages, so a crowd compresses its atlas once.
"""

from __future__ import annotations

import ctypes
import hashlib
from dataclasses import dataclass

import moderngl
import numpy as np

from engine.atomic import atomic_write
from engine.errors import InvalidValueError
from engine.paths import cache_dir
from engine.render import block_compression

_RGBA = 0x1908
_UNSIGNED_BYTE = 0x1401
_TEXTURE_2D_ARRAY = 0x8C1A
_COMPRESSED_IMAGE_SIZE = 0x86A0
DXT3, DXT5, BPTC = 0x83F2, 0x83F3, 0x8E8C


@dataclass(frozen=True)
class AtlasFormat:
    """One way to store the pages: GL formats of the albedo and normal pages, how ids are kept, bytes per texel."""

    name: str
    albedo_gl: int | None  # None: RGBA8
    normal_gl: int | None
    region_scale: float  # region + 1 = round(alpha * region_scale)
    max_regions: int  # the largest region + 1 it keeps exact
    separate_ids: bool = False  # ids in an R8 page of their own
    palette_alpha: bool = False  # write the BC3 alpha blocks ourselves (the 6-value palette)

    @property
    def bytes_per_texel(self) -> float:
        """Bytes per atlas texel, albedo + normal (+ ids)."""
        per_page = sum(4.0 if fmt is None else 1.0 for fmt in (self.albedo_gl, self.normal_gl))
        return per_page + (1.0 if self.separate_ids else 0.0)

    @property
    def fraction_of_rgba8(self) -> float:
        return self.bytes_per_texel / 8.0

    def codec(self, gl_format: int, albedo: bool) -> str:
        """How a page of ``gl_format`` is encoded: by the driver ("driver") or block_compression's alpha mode."""
        if gl_format == BPTC:
            return "driver"
        if albedo:
            return "palette" if self.palette_alpha else "explicit"
        return "smooth"

    def check(self, regions: int) -> None:
        """Refuse a template of more ``regions`` than this format keeps exact."""
        if regions > self.max_regions:
            raise InvalidValueError(f"atlas format {self.name!r} keeps at most {self.max_regions} region ids exact; "
                                    f"the pages hold {regions} regions (use bc7 or rgba8)")


FORMATS = {f.name: f for f in (
    AtlasFormat("rgba8", None, None, 255.0, 255),
    AtlasFormat("bc2", DXT3, DXT5, 15.0, 15),
    AtlasFormat("bc3", DXT5, DXT5, 5.0, 5, palette_alpha=True),
    AtlasFormat("bc7", BPTC, BPTC, 255.0, 255, separate_ids=True),
)}


AUTO = "auto"
BUDGET_BYTES = 1 << 30  # one texture array at most for auto's RGBA8: a margin below the ~1.5 GiB llvmpipe
# allocates in one texture (23 layers of 4096 x 4096 RGBA8 load, 24 do not), and a fixed budget keeps a scene that
# loads here loading on GPUs with less memory


def atlas_format(name: str) -> AtlasFormat:
    """The format called ``name`` (``auto`` is resolved by :func:`resolve_format`)."""
    if name not in FORMATS:
        raise InvalidValueError(f"atlas format must be one of {[AUTO, *FORMATS]}, got {name!r}")
    return FORMATS[name]


def resolve_format(name: str, page_sizes: np.ndarray, regions: int) -> AtlasFormat:
    """``name``'s format; for ``auto``: RGBA8 (exact) while its albedo array of the pages (P, 2) (w, h) stays within
    BUDGET_BYTES, else BC2 (a quarter of the bytes at about 38 dB against RGBA8 frames, benchmarks.templates;
    BC7 for more than 15 regions)."""
    if name != AUTO:
        return atlas_format(name)
    placement = place_pages(page_sizes)
    rgba8 = placement.layers * placement.size[0] * placement.size[1] * 4
    if rgba8 <= BUDGET_BYTES:
        return FORMATS["rgba8"]
    return FORMATS["bc2"] if regions <= FORMATS["bc2"].max_regions else FORMATS["bc7"]


@dataclass(frozen=True)
class Placement:
    """Where each page lies in the texture array: its layer and the row it starts at (pages of a layer are
    stacked from row 0 up), and the layers' (w, h), multiples of 4."""

    layer: np.ndarray  # (P,) int64
    y: np.ndarray  # (P,) int64
    size: tuple[int, int]
    layers: int


def place_pages(sizes: np.ndarray, multiple: int = 4) -> Placement:
    """Stack pages of ``sizes`` (P, 2) (w, h) into as few layers of the largest page's size as they fit
    (first fit, tallest first): the level pages and the partly filled last page of each template share layers
    instead of each taking a whole one."""
    sizes = np.asarray(sizes, np.int64).reshape(-1, 2)
    w = int(-(-sizes[:, 0].max() // multiple) * multiple)
    h = int(-(-sizes[:, 1].max() // multiple) * multiple)
    rounded = -(-sizes[:, 1] // multiple) * multiple
    layer, y = np.zeros(len(sizes), np.int64), np.zeros(len(sizes), np.int64)
    used: list[int] = []
    for i in np.argsort(-rounded, kind="stable"):
        for k, filled in enumerate(used):
            if filled + rounded[i] <= h:
                layer[i], y[i] = k, filled
                used[k] += int(rounded[i])
                break
        else:
            layer[i], y[i] = len(used), 0
            used.append(int(rounded[i]))
    return Placement(layer, y, (w, h), len(used))


def stack_pages(images: list[np.ndarray], placement: Placement) -> np.ndarray:
    """(layers, h, w, 4) uint8: ``images`` (h, w, 4) where ``placement`` puts them, the rest zero (empty)."""
    w, h = placement.size
    stack = np.zeros((placement.layers, h, w, 4), np.uint8)
    for image, layer, y in zip(images, placement.layer, placement.y):
        stack[layer, y: y + image.shape[0], : image.shape[1]] = image
    return stack


def array_uv(uv: np.ndarray, page: np.ndarray, images: list[np.ndarray], placement: Placement) -> np.ndarray:
    """(N, 4) uv rectangles normalised to each record's page (``page`` (N,), -1: none) as uv of the array layer
    ``placement`` put that page in."""
    index = np.maximum(page, 0)
    sizes = np.array([p.shape[1::-1] for p in images], np.float64)[index]  # (N, 2) w, h
    w, h = placement.size
    y = placement.y[index].astype(np.float64)
    u0, v0, u1, v1 = (uv[:, k].astype(np.float64) for k in range(4))
    return np.stack([u0 * sizes[:, 0] / w, (y + v0 * sizes[:, 1]) / h, u1 * sizes[:, 0] / w,
                     (y + v1 * sizes[:, 1]) / h], axis=1).astype(np.float32)


class _GL:
    """The few raw GL entry points moderngl does not wrap (compressed texture arrays), from the current context."""

    def __init__(self) -> None:
        lookup = self._loader()
        u, i, p = ctypes.c_uint, ctypes.c_int, ctypes.c_void_p
        self.bind = lookup("glBindTexture", None, u, u)
        self.image3d = lookup("glTexImage3D", None, u, i, i, i, i, i, i, u, u, p)
        self.compressed3d = lookup("glCompressedTexImage3D", None, u, i, u, i, i, i, i, i, p)
        self.get_compressed = lookup("glGetCompressedTexImage", None, u, i, p)
        self.level_parameter = lookup("glGetTexLevelParameteriv", None, u, i, u, ctypes.POINTER(i))

    @staticmethod
    def _loader():
        try:  # EGL (headless) and, through GLVND, the window's context
            egl = ctypes.CDLL("libEGL.so.1")
            egl.eglGetProcAddress.restype, egl.eglGetProcAddress.argtypes = ctypes.c_void_p, [ctypes.c_char_p]

            def lookup(name, restype, *argtypes):
                address = egl.eglGetProcAddress(name.encode())
                if not address:
                    raise OSError(f"GL function {name} not found")
                return ctypes.CFUNCTYPE(restype, *argtypes)(address)
            return lookup
        except OSError:
            library = ctypes.CDLL("libGL.so.1")

            def lookup(name, restype, *argtypes):
                function = getattr(library, name)
                function.restype, function.argtypes = restype, list(argtypes)
                return function
            return lookup


_gl: _GL | None = None


def _raw_gl() -> _GL:
    global _gl
    if _gl is None:
        _gl = _GL()
    return _gl


def _drain_errors(ctx: moderngl.Context) -> None:
    """Clear errors earlier GL calls left, so the checks below see only their own."""
    for _ in range(16):
        if ctx.error == "GL_NO_ERROR":
            return


def compress(ctx: moderngl.Context, stack: np.ndarray, gl_format: int) -> np.ndarray:
    """The driver's compression of ``stack`` (L, h, w, 4) uint8 into ``gl_format``: the compressed bytes (uint8)."""
    gl = _raw_gl()
    _drain_errors(ctx)
    scratch = ctx.texture_array((stack.shape[2], stack.shape[1], stack.shape[0]), 4)
    gl.bind(_TEXTURE_2D_ARRAY, scratch.glo)
    data = np.ascontiguousarray(stack)
    gl.image3d(_TEXTURE_2D_ARRAY, 0, gl_format, stack.shape[2], stack.shape[1], stack.shape[0], 0, _RGBA,
               _UNSIGNED_BYTE, data.ctypes.data)
    size = ctypes.c_int()
    gl.level_parameter(_TEXTURE_2D_ARRAY, 0, _COMPRESSED_IMAGE_SIZE, ctypes.byref(size))
    out = np.zeros(size.value, np.uint8)
    gl.get_compressed(_TEXTURE_2D_ARRAY, 0, out.ctypes.data)
    scratch.release()
    if ctx.error != "GL_NO_ERROR" or size.value != stack.shape[0] * stack.shape[1] * stack.shape[2]:
        raise InvalidValueError(f"the GL driver could not compress {stack.shape} texels to format {gl_format:#x}")
    return out


def compressed_array(ctx: moderngl.Context, data: np.ndarray, size: tuple[int, int, int],
                     gl_format: int) -> moderngl.TextureArray:
    """A texture array (w, h, layers) whose storage is the compressed bytes ``data`` of ``gl_format``."""
    gl = _raw_gl()
    _drain_errors(ctx)
    texture = ctx.texture_array(size, 4)  # a name moderngl owns; its storage is replaced below
    gl.bind(_TEXTURE_2D_ARRAY, texture.glo)
    data = np.ascontiguousarray(data, np.uint8)
    gl.compressed3d(_TEXTURE_2D_ARRAY, 0, gl_format, size[0], size[1], size[2], 0, data.size, data.ctypes.data)
    _refused(ctx, texture, size, data.size)
    return texture


def _refused(ctx: moderngl.Context, texture: moderngl.TextureArray, size: tuple[int, int, int], nbytes: int) -> None:
    """Raise (and free ``texture``) if the driver refused it: a texture array too large for it, most likely
    (llvmpipe takes at most about 1.5 GiB in one texture), rather than draw nothing."""
    error = ctx.error
    if error != "GL_NO_ERROR":
        texture.release()
        raise InvalidValueError(f"the GL driver refused a {size[0]} x {size[1]} x {size[2]} texture array of "
                                f"{nbytes / 1e6:.0f} MB ({error}): use a compressed atlas_format (bc2: a quarter "
                                f"of the bytes) or fewer templates")


def encode_page_stack(ctx: moderngl.Context, stack: np.ndarray, covered: np.ndarray, codec: str,
                      gl_format: int) -> np.ndarray:
    """The compressed bytes of a page stack (L, h, w, 4) uint8 whose ``covered`` (L, h, w) texels show something:
    empty texels take their block's mean colour first; albedo ids go into alpha as ``codec`` keeps them."""
    stack = stack.copy()
    block_compression.fill_empty(stack, covered)
    if codec == "explicit":
        stack[..., 3] = stack[..., 3] * 17  # 4-bit explicit alpha: id k stored as k, read as 17 k / 255
    if codec == "driver":
        return compress(ctx, stack, gl_format)
    return block_compression.encode(stack, codec).reshape(-1)


CACHE_VERSION = 1  # of the encoders' output: a change makes every cached block file stale


def cached_blocks(ctx: moderngl.Context, stack: np.ndarray, covered: np.ndarray, codec: str,
                  gl_format: int) -> np.ndarray:
    """:func:`encode_page_stack`, kept in the bake cache (engine/impostor/cache.py) under a hash of the pages and
    the codec, so a crowd compresses its atlas once, not at every start; an unreadable entry is made again."""
    digest = hashlib.blake2b(digest_size=16)
    digest.update(f"{CACHE_VERSION} {codec} {gl_format} {stack.shape}".encode())
    digest.update(memoryview(np.ascontiguousarray(stack)).cast("B"))
    path = cache_dir() / f"atlas-{codec}-{digest.hexdigest()}.npy"
    expected = stack.shape[0] * stack.shape[1] * stack.shape[2]
    if path.is_file():
        try:
            blocks = np.load(path, allow_pickle=False)
            if blocks.dtype == np.uint8 and blocks.shape == (expected,):
                return blocks
        except (OSError, ValueError):
            pass  # damaged: encode again
    blocks = encode_page_stack(ctx, stack, covered, codec, gl_format)
    try:
        with atomic_write(path) as handle:
            np.save(handle, blocks, allow_pickle=False)
    except OSError:
        pass  # a read-only cache costs time, not correctness
    return blocks


@dataclass
class AtlasArrays:
    """The GPU texture arrays of one set of pages in one format, and the bytes they hold."""

    albedo: moderngl.TextureArray
    normal: moderngl.TextureArray
    ids: moderngl.TextureArray | None
    placement: Placement  # where each page lies
    nbytes: int

    @property
    def size(self) -> tuple[int, int]:
        """(w, h) of every layer."""
        return self.placement.size

    def release(self) -> None:
        for texture in (self.albedo, self.normal, self.ids):
            if texture is not None:
                texture.release()


def upload_pages(ctx: moderngl.Context, albedo: list[np.ndarray], normal: list[np.ndarray],
                 fmt: AtlasFormat) -> AtlasArrays:
    """Albedo and normal pages (h, w, 4) uint8, ids in albedo alpha, as texture arrays in ``fmt``, nearest filtered,
    the pages stacked into layers by :func:`place_pages`."""
    placement = place_pages(np.array([p.shape[1::-1] for p in albedo]))
    albedo_stack, normal_stack = stack_pages(albedo, placement), stack_pages(normal, placement)
    layers, h, w, _ = albedo_stack.shape
    ids = albedo_stack[..., 3]
    fmt.check(int(ids.max(initial=0)))
    covered = ids > 0
    textures, total = [], 0
    for stack, gl_format, is_albedo in ((albedo_stack, fmt.albedo_gl, True), (normal_stack, fmt.normal_gl, False)):
        if gl_format is None:
            _drain_errors(ctx)
            texture = ctx.texture_array((w, h, layers), 4, stack.tobytes())
            _refused(ctx, texture, (w, h, layers), stack.nbytes)
            total += stack.nbytes
        else:
            blocks = cached_blocks(ctx, stack, covered, fmt.codec(gl_format, is_albedo), gl_format)
            texture = compressed_array(ctx, blocks, (w, h, layers), gl_format)
            total += blocks.size
        texture.filter = (moderngl.NEAREST, moderngl.NEAREST)  # region ids must not be interpolated
        textures.append(texture)
    id_texture = None
    if fmt.separate_ids:
        id_texture = ctx.texture_array((w, h, layers), 1, np.ascontiguousarray(ids).tobytes())
        id_texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
        total += ids.nbytes
    return AtlasArrays(textures[0], textures[1], id_texture, placement, total)
