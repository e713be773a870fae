"""Hi-Z occlusion culling: the buildings' depth from the view, a max-depth pyramid, and a sphere test per agent.

The city's casters (every triangle above the ground, the same vertex
shader as the frame's city pass, so the same depths) are drawn depth-only
at the view's resolution and read back; :func:`reduce_max` halves it level
by level, each texel the farthest of the four below it. An agent's sphere
(camera-relative centre, grown radius) projects into a pixel rectangle
(the 8 corners of its cube, all in front of the near plane); at the level
where that rectangle spans at most 2 texels a side, the agent is hidden if
its nearest window depth is beyond the farthest depth of every texel it
covers. A pixel the agent could show has the city's depth there at most
that maximum, so the test never hides an agent the frame would draw.
"""

from __future__ import annotations

import math

import moderngl
import numba as nb
import numpy as np

from engine.gl import read_depth
from engine.render.scene_gpu import SceneGPU

DEPTH_EPS = 1e-6  # window depth: the pre-pass and the frame's city pass write the same depths; a margin anyway


@nb.njit(cache=True)
def reduce_max(src, dst):
    """dst (ceil(h/2), ceil(w/2)) = the maximum of each 2 x 2 block of src (h, w) (edge blocks: what exists)."""
    h, w = src.shape
    for i in range(dst.shape[0]):
        for j in range(dst.shape[1]):
            m = src[2 * i, 2 * j]
            if 2 * j + 1 < w:
                m = max(m, src[2 * i, 2 * j + 1])
            if 2 * i + 1 < h:
                m = max(m, src[2 * i + 1, 2 * j])
                if 2 * j + 1 < w:
                    m = max(m, src[2 * i + 1, 2 * j + 1])
            dst[i, j] = m


def level_shapes(height: int, width: int) -> np.ndarray:
    """(levels, 2) int64 rows and columns of each pyramid level, (height, width) down to 1 x 1."""
    shapes = [(height, width)]
    while shapes[-1] != (1, 1):
        h, w = shapes[-1]
        shapes.append(((h + 1) // 2, (w + 1) // 2))
    return np.array(shapes, np.int64)


def pyramid(depth: np.ndarray, flat: np.ndarray | None = None) -> list[np.ndarray]:
    """Levels of max depth, level 0 the (h, w) float32 depth itself, down to 1 x 1, as views into ``flat``
    (every level one after the other; made here when not given)."""
    shapes = level_shapes(*depth.shape)
    sizes = shapes[:, 0] * shapes[:, 1]
    if flat is None or flat.size != sizes.sum():
        flat = np.empty(int(sizes.sum()), np.float32)
    starts = np.concatenate([[0], np.cumsum(sizes)])
    levels = [flat[starts[k]: starts[k + 1]].reshape(shapes[k]) for k in range(len(shapes))]
    levels[0][:] = depth
    for a, b in zip(levels, levels[1:]):
        reduce_max(a, b)
    return levels


@nb.njit(cache=True)
def _max_over(level, i0, i1, j0, j1):
    m = np.float32(0.0)
    for i in range(max(i0, 0), min(i1, level.shape[0] - 1) + 1):
        for j in range(max(j0, 0), min(j1, level.shape[1] - 1) + 1):
            m = max(m, level[i, j])
    return m


@nb.njit(cache=True, parallel=True)
def hiz_cull(position, eye, rotation, projection, width, height, centre_y, radius, flat, offsets, shapes, hidden):
    """Mark ``hidden`` (n,) uint8 the agents whose sphere lies behind every covered texel of the pyramid.

    position (n, 3) float32 feet; eye (3,) float64; rotation (3, 3) the
    view's rotation (rows: right, up, -forward); projection (4, 4); the
    pyramid's levels are flattened in ``flat`` at ``offsets`` with
    ``shapes`` (levels, 2) (rows, columns).
    """
    near = projection[2, 3] / (projection[2, 2] - 1.0)
    far = projection[2, 3] / (projection[2, 2] + 1.0)
    px, py = projection[0, 0], projection[1, 1]
    for r in nb.prange(position.shape[0]):
        c0 = np.float64(position[r, 0]) - eye[0]
        c1 = np.float64(position[r, 1]) + centre_y - eye[1]
        c2 = np.float64(position[r, 2]) - eye[2]
        vx = rotation[0, 0] * c0 + rotation[0, 1] * c1 + rotation[0, 2] * c2
        vy = rotation[1, 0] * c0 + rotation[1, 1] * c1 + rotation[1, 2] * c2
        depth = -(rotation[2, 0] * c0 + rotation[2, 1] * c1 + rotation[2, 2] * c2)  # along the view direction
        nearest = depth - radius
        if not (nearest > near * 1.001) or nearest >= far:
            continue  # crosses the near plane (or NaN): never hidden
        x_lo, x_hi, y_lo, y_hi = 1e300, -1e300, 1e300, -1e300
        for k in range(8):
            x = vx + (radius if k & 1 else -radius)
            y = vy + (radius if k & 2 else -radius)
            z = depth + (radius if k & 4 else -radius)
            sx, sy = px * x / z, py * y / z
            x_lo, x_hi = min(x_lo, sx), max(x_hi, sx)
            y_lo, y_hi = min(y_lo, sy), max(y_hi, sy)
        if x_hi < -1.0 or x_lo > 1.0 or y_hi < -1.0 or y_lo > 1.0:
            continue  # off the screen: the frustum test decides
        j0 = int(math.floor((max(x_lo, -1.0) * 0.5 + 0.5) * width)) - 1
        j1 = int(math.floor((min(x_hi, 1.0) * 0.5 + 0.5) * width)) + 1
        i0 = int(math.floor((max(y_lo, -1.0) * 0.5 + 0.5) * height)) - 1
        i1 = int(math.floor((min(y_hi, 1.0) * 0.5 + 0.5) * height)) + 1
        level = 0
        while level < shapes.shape[0] - 1 and max(j1 - j0, i1 - i0) > 1:
            j0, j1, i0, i1 = j0 // 2, j1 // 2, i0 // 2, i1 // 2
            level += 1
        rows, cols = shapes[level, 0], shapes[level, 1]
        tex = flat[offsets[level]: offsets[level] + rows * cols].reshape(rows, cols)
        city = _max_over(tex, i0, i1, j0, j1)
        ndc = (projection[2, 2] * -nearest + projection[2, 3]) / nearest
        if ndc * 0.5 + 0.5 > city + DEPTH_EPS:
            hidden[r] = 1


class HiZ:
    """The depth pre-pass target of one view size, and the cull (see the module docstring)."""

    def __init__(self, scene: SceneGPU, width: int, height: int) -> None:
        self.scene, self.size = scene, (int(width), int(height))
        ctx = scene.ctx
        self.fbo = ctx.framebuffer(depth_attachment=ctx.depth_texture(self.size))
        self.shapes = level_shapes(self.size[1], self.size[0])  # the pyramid's storage, made once per size
        sizes = self.shapes[:, 0] * self.shapes[:, 1]
        self.offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
        self.flat = np.empty(int(sizes.sum()), np.float32)

    def depth(self, camera) -> np.ndarray:
        """The buildings' window depth (h, w) float32 from ``camera``, row 0 at the bottom (1.0: nothing)."""
        ctx = self.scene.ctx
        self.fbo.use()
        ctx.viewport = (0, 0, *self.size)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.CULL_FACE)
        self.fbo.clear(depth=1.0)
        if self.scene.city is not None:
            self.scene.city.draw_depth(camera)
        return read_depth(self.fbo)

    def cull(self, camera, position: np.ndarray, centre_y: float, radius: float, hidden: np.ndarray) -> None:
        pyramid(self.depth(camera), self.flat)
        rotation = camera.view_rel()[:3, :3].astype(np.float64)
        hiz_cull(position, camera.eye.astype(np.float64), rotation, camera.projection().astype(np.float64),
                 self.size[0], self.size[1], float(centre_y), float(radius), self.flat, self.offsets, self.shapes,
                 hidden)

    def release(self) -> None:
        self.fbo.release()
