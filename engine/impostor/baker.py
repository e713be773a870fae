"""The baker: render a template from every view of a layout, fit quads, pack pages.

For each kept keyframe and each view direction ``v`` of the layout, a
perspective camera at ``centre + distance * v`` (its up vector from the
layout, so even the view straight down has a defined roll) renders the
template's G-buffer (albedo + region, normal + depth) into one tile of a
large framebuffer; tiles are read back a batch at a time. Per sample, the
visible pixels are re-projected to 3-D with the depth buffer, a plane is
fitted (see :mod:`engine.impostor.plane`), the crop rectangle of the
visible pixels is cast onto it to give the quad, and the crop is packed
into atlas pages with a 1-pixel gutter, slots aligned to 4-pixel blocks. Packing order: texture group,
keyframe, elevation ring, then decreasing height, so a far agent's
group-0 samples share few pages.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np
from tqdm import tqdm

from engine.camera import look_at, perspective
from engine.character.gpu import MeshRenderer, gbuffer
from engine.character.model import CharacterModel
from engine.errors import InvalidValueError
from engine.gl import headless_context, read_depth, read_rgba8
from engine.impostor.database import ImpostorDatabase
from engine.impostor.layouts import LatLongLayout, ViewLayout
from engine.impostor.packing import BLOCK, pack_shelves
from engine.impostor.plane import PLANES, cast_onto_plane, fit_plane

BAKER_VERSION = 3  # 2: the origin plane passes through the template's centre; 3: slots aligned to 4 pixels
TILE_TARGET = 2048  # framebuffer edge for one batch of tiles, pixels


@dataclass(frozen=True)
class BakeParams:
    """Bake settings.

    image_size : pixels of one sample's square image (the thesis: 128..256).
    distance : metres from the eye to the template's centre when sampling
        (the activation distance: where impostors replace polygons).
    plane : "displaced" (default), "origin" or "pca".
    mirror : store only one of each mirror pair (needs an even keyframe
        count and a template whose mirror image is the keyframe F/2 later).
    page_size : maximum atlas page edge, pixels.
    keyframes : keep this many evenly spaced keyframes (None: all).
    """

    image_size: int = 128
    distance: float = 20.0
    plane: str = "displaced"
    mirror: bool = False
    page_size: int = 4096
    keyframes: int | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.image_size, int) or not 8 <= self.image_size <= 1024:
            raise InvalidValueError(f"image_size must be an integer in 8..1024, got {self.image_size!r}")
        if not (isinstance(self.distance, (int, float)) and math.isfinite(self.distance) and self.distance > 0):
            raise InvalidValueError(f"distance must be a positive number of metres, got {self.distance!r}")
        if self.plane not in PLANES:
            raise InvalidValueError(f"plane must be one of {PLANES}, got {self.plane!r}")
        smallest = -(-(self.image_size + 2) // BLOCK) * BLOCK  # one slot: the image, its gutter, block-aligned
        if (not isinstance(self.page_size, int) or not smallest <= self.page_size <= 16384
                or self.page_size % BLOCK):
            raise InvalidValueError(f"page_size must be a multiple of {BLOCK} in {smallest}..16384, "
                                    f"got {self.page_size!r}")
        if self.keyframes is not None and (not isinstance(self.keyframes, int) or self.keyframes < 1):
            raise InvalidValueError(f"keyframes must be a positive integer or None, got {self.keyframes!r}")


REFERENCE_HEIGHT_PX = 768  # the reference screen the default bake resolution is chosen for (1024 x 768)
REFERENCE_FOVY_DEG = 50.0  # the demo camera's vertical field of view


def bake_for_activation(activation: float, radius: float, height_px: int = REFERENCE_HEIGHT_PX,
                        fovy_deg: float = REFERENCE_FOVY_DEG, **params: object) -> BakeParams:
    """Bake parameters whose images map 1:1 onto the reference screen at the activation distance.

    Sampled at the activation distance (where impostors replace polygons),
    with images as many pixels wide as the template's bounding sphere covers
    there on a ``height_px`` screen of ``fovy_deg``: nearer agents are
    polygons, farther ones minified impostors, none magnified. For the
    walker (radius 1.0 m) at 12 m: 138 px.
    """
    if not (math.isfinite(activation) and activation > 0 and math.isfinite(radius) and radius > 0):
        raise InvalidValueError(f"activation {activation!r} and radius {radius!r} must be positive")
    distance = max(float(activation), 1.05 * float(radius))
    focal = height_px / (2.0 * math.tan(math.radians(fovy_deg) / 2.0))
    size = focal * 2.0 * math.tan(math.asin(min(radius / distance, 0.999)))
    return BakeParams(image_size=int(min(max(round(size), 8), 1024)), distance=distance, **params)


@dataclass
class BakeCamera:
    """Camera of one sample: matrices (4, 4), eye (3,), direction towards the eye (3,)."""

    eye: np.ndarray
    towards_eye: np.ndarray
    view_proj: np.ndarray
    inverse: np.ndarray
    size: int


def bake_camera(centre: np.ndarray, radius: float, direction: np.ndarray, up: np.ndarray,
                distance: float, size: int) -> BakeCamera:
    """Perspective camera at ``centre + distance * direction`` framing the bounding sphere exactly."""
    if distance <= 1.05 * radius:
        raise InvalidValueError(f"bake distance {distance} m must exceed the template radius {radius:.3f} m by 5%")
    eye = centre + distance * direction
    fovy = 2.0 * math.asin(radius / distance)
    view_proj = perspective(fovy, 1.0, distance - 1.05 * radius, distance + 1.05 * radius) @ look_at(eye, centre, up)
    return BakeCamera(eye, np.asarray(direction, np.float64), view_proj, np.linalg.inv(view_proj), size)


def unproject(cam: BakeCamera, px: np.ndarray, py: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Character-frame points (n, 3) of pixel coordinates (n,) and window depths (n,) in [0, 1]."""
    ndc = np.stack([px / cam.size * 2 - 1, py / cam.size * 2 - 1, depth * 2 - 1, np.ones_like(px)], axis=1)
    h = ndc @ cam.inverse.T
    return h[:, :3] / h[:, 3:4]


def visible_points(cam: BakeCamera, depth: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Re-projected centres (n, 3) of the visible pixels of one sample."""
    py, px = np.nonzero(mask)
    return unproject(cam, px + 0.5, py + 0.5, depth[py, px].astype(np.float64))


def fit_quad(cam: BakeCamera, depth: np.ndarray, mask: np.ndarray, plane: str, centre: np.ndarray | None = None):
    """Crop (x, y, w, h), quad corners (4, 3), plane point (3,) and normal (3,) of one sample, or None if empty."""
    if not mask.any():
        return None
    rows, cols = np.nonzero(mask.any(axis=1))[0], np.nonzero(mask.any(axis=0))[0]
    x0, x1, y0, y1 = cols[0], cols[-1] + 1, rows[0], rows[-1] + 1
    point, normal = fit_plane(visible_points(cam, depth, mask), cam.towards_eye, plane, centre)
    edges = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)
    near = unproject(cam, edges[:, 0], edges[:, 1], np.zeros(4))
    corners = cast_onto_plane(cam.eye, near, point, normal)
    return (int(x0), int(y0), int(x1 - x0), int(y1 - y0)), corners, point, normal


def _records_to_render(layout: ViewLayout, keyframes: int, mirror: bool) -> tuple[np.ndarray, np.ndarray]:
    """Source record of every record (N,), and whether it is mirrored (N,)."""
    views = np.tile(np.arange(layout.count), keyframes)
    frames = np.repeat(np.arange(keyframes), layout.count)
    source = frames * layout.count + views
    mirrored = np.zeros(len(source), dtype=bool)
    if mirror:
        if keyframes % 2:
            raise InvalidValueError(f"mirroring needs an even number of keyframes, got {keyframes}")
        partner = np.tile(layout.mirror(np.arange(layout.count)), keyframes)
        mirrored = views > partner
        source = np.where(mirrored, ((frames + keyframes // 2) % keyframes) * layout.count + partner, source)
    return source.astype(np.int32), mirrored


def _packing_order(layout: ViewLayout, stored: np.ndarray, heights: np.ndarray) -> np.ndarray:
    """Order of the stored records for packing: group, keyframe, ring, decreasing height."""
    view = stored % layout.count
    frame = stored // layout.count
    group = layout.groups()[view]
    ring = layout.ring_of(view)
    return np.lexsort((-heights, ring, frame, group))


def bake(model: CharacterModel, layout: ViewLayout | None = None, params: BakeParams | None = None,
         progress: bool = True) -> ImpostorDatabase:
    """Bake ``model`` into an :class:`ImpostorDatabase` (headless GL)."""
    layout = layout or LatLongLayout()
    params = params or BakeParams()
    started = time.perf_counter()
    kept = _kept_keyframes(model.keyframes, params.keyframes)
    size = params.image_size
    ctx = headless_context()
    renderer = MeshRenderer(ctx, model)
    centre, radius = renderer.centre, renderer.radius
    if not radius > 1e-6:
        renderer.release()
        raise InvalidValueError(f"template {model.name!r} has no extent (all vertices at one point)")
    directions = layout.decode(np.arange(layout.count))
    ups = layout.camera_up(np.arange(layout.count))
    cameras = [bake_camera(centre, radius, directions[i], ups[i], params.distance, size) for i in range(layout.count)]

    source, mirrored = _records_to_render(layout, len(kept), params.mirror)
    stored = np.unique(source)
    tiles = max(1, TILE_TARGET // size)
    fbo = gbuffer(ctx, tiles * size, tiles * size)
    crops: dict[int, tuple] = {}
    batch = tiles * tiles
    bar = tqdm(total=len(stored), desc=f"baking {model.name}", unit="view", disable=not progress, leave=False)
    try:
        for start in range(0, len(stored), batch):
            chunk = stored[start:start + batch]
            fbo.use()
            ctx.enable(ctx.DEPTH_TEST)
            ctx.disable(ctx.CULL_FACE)
            fbo.clear(0, 0, 0, 0, depth=1.0)
            for slot, record in enumerate(chunk):
                frame, view = divmod(int(record), layout.count)
                row, col = divmod(slot, tiles)
                ctx.viewport = (col * size, row * size, size, size)
                cam = cameras[view]
                renderer.draw(int(kept[frame]), cam.view_proj, cam.towards_eye)
            albedo, normal, depth = read_rgba8(fbo, 0), read_rgba8(fbo, 1), read_depth(fbo)
            for slot, record in enumerate(chunk):
                row, col = divmod(slot, tiles)
                window = np.s_[row * size:(row + 1) * size, col * size:(col + 1) * size]
                a, n, d = albedo[window], normal[window], depth[window]
                fitted = fit_quad(cameras[int(record) % layout.count], d, a[..., 3] > 0, params.plane, centre)
                if fitted is not None:
                    (x, y, w, h), corners, point, plane_normal = fitted
                    crops[int(record)] = (a[y:y + h, x:x + w].copy(), n[y:y + h, x:x + w].copy(), corners,
                                          plane_normal, float((point - centre) @ cameras[int(record) % layout.count].towards_eye))
            bar.update(len(chunk))
    finally:
        bar.close()
        fbo.release()
        renderer.release()
    db = _assemble(model, layout, params, kept, source, mirrored, crops, centre, radius)
    db.info["bake_seconds"] = time.perf_counter() - started
    return db


def _kept_keyframes(available: int, wanted: int | None) -> np.ndarray:
    if wanted is None:
        return np.arange(available)
    if wanted > available:
        raise InvalidValueError(f"{wanted} keyframes asked for, the template has {available}")
    return np.floor(np.arange(wanted) * available / wanted).astype(np.int64)


def _assemble(model, layout, params, kept, source, mirrored, crops, centre, radius) -> ImpostorDatabase:
    """Pack the crops into pages and fill every record."""
    n = len(source)
    with_pixels = np.array(sorted(crops), dtype=np.int64)
    sizes = np.array([[crops[r][0].shape[1], crops[r][0].shape[0]] for r in with_pixels], dtype=np.int64).reshape(-1, 2)
    order = _packing_order(layout, with_pixels, sizes[:, 1]) if len(with_pixels) else np.zeros(0, np.int64)
    packing = pack_shelves(sizes[order], params.page_size, gutter=1, align=BLOCK)
    albedo_pages = [np.zeros((h, packing.width, 4), np.uint8) for h in packing.heights]
    normal_pages = [np.zeros((h, packing.width, 4), np.uint8) for h in packing.heights]
    page = np.full(n, -1, np.int16)
    rect = np.zeros((n, 4), np.int32)
    uv = np.zeros((n, 4), np.float32)
    corners = np.zeros((n, 4, 3), np.float32)
    normal = np.zeros((n, 3), np.float32)
    plane_depth = np.zeros(n, np.float32)
    for slot, i in enumerate(order):
        record = int(with_pixels[i])
        a, nrm, quad, plane_normal, depth = crops[record]
        p, x, y = int(packing.page[slot]), int(packing.x[slot]), int(packing.y[slot])
        h, w = a.shape[:2]
        albedo_pages[p][y:y + h, x:x + w] = a
        normal_pages[p][y:y + h, x:x + w] = nrm
        page_h = albedo_pages[p].shape[0]
        page[record], rect[record] = p, (x, y, w, h)
        uv[record] = (x / packing.width, y / page_h, (x + w) / packing.width, (y + h) / page_h)
        corners[record], normal[record], plane_depth[record] = quad, plane_normal, depth
    flip_x = np.array([-1.0, 1.0, 1.0], np.float32)
    for record in np.flatnonzero(mirrored):
        src = source[record]
        page[record], rect[record], plane_depth[record] = page[src], rect[src], plane_depth[src]
        u0, v0, u1, v1 = uv[src]
        uv[record] = (u1, v0, u0, v1)
        corners[record] = corners[src][[1, 0, 3, 2]] * flip_x
        normal[record] = normal[src] * flip_x
    db = ImpostorDatabase(
        layout=layout, keyframes=len(kept), params={**asdict(params), "kept_keyframes": kept.tolist()},
        centre=np.asarray(centre, np.float64), radius=float(radius), region_names=model.region_names,
        cycle_length=model.cycle_length, albedo_pages=albedo_pages, normal_pages=normal_pages,
        page=page, rect=rect, uv=uv, corners=corners, normal=normal, plane_depth=plane_depth,
        mirrored=mirrored, source=source, model=model,
    )
    db.info.update(samples=n, stored=int(len(with_pixels)), pages=len(albedo_pages),
                   tight_bytes=db.tight_bytes, grid_bytes=db.grid_bytes, baker_version=BAKER_VERSION,
                   template=model.name, triangles=model.triangles)
    return db
