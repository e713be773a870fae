"""Views and their outputs: what a frame is drawn from and into.

A :class:`View` is data: a camera (perspective or orthographic), the
target it is drawn into, and this frame's :class:`DrawList` (which agents
the selection kept, grouped for drawing, and their instance rows). The
:class:`Views` resource holds them in order; the first is the main view.
Selection and every pass run once per view, so a light's view or a
minimap is just another entry. ``View.passes`` limits which passes draw
into it (None: all).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import moderngl
import numpy as np

from engine.errors import InvalidValueError, MissingResourceError
from engine.render.view import Camera

SKY = (0.62, 0.72, 0.85)


@dataclass
class DrawList:
    """One view's selection and instances for this frame.

    impostor_rows, polygon_rows : live agent rows, grouped by atlas page and
    by keyframe (``page_starts`` (pages + 1,), ``frame_starts`` (keyframes + 1,));
    impostors, polygons : their instance rows (InstanceLayout lanes), filled by GatherInstances;
    kind, choice : per agent (n,) int8 CULLED/IMPOSTOR/POLYGON and int32 record or keyframe;
    lod : per agent (n,) int32 texture level of an impostor (0: full resolution);
    hidden : per agent (n,) uint8, 1 where the culling system found the agent occluded (empty: no occlusion
    culling in this view); frustum_culled, occluded : this frame's counts (culled = every agent not drawn).
    """

    impostor_rows: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    polygon_rows: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    page_starts: np.ndarray = field(default_factory=lambda: np.zeros(1, np.int64))
    frame_starts: np.ndarray = field(default_factory=lambda: np.zeros(1, np.int64))
    impostors: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.float32))
    polygons: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.float32))
    kind: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int8))
    choice: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    lod: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    eye: np.ndarray = field(default_factory=lambda: np.zeros(3))
    n_impostors: int = 0
    n_polygons: int = 0
    culled: int = 0
    hidden: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint8))
    frustum_culled: int = 0
    occluded: int = 0
    culling_ms: float = 0.0


class RenderTarget:
    """A framebuffer to draw a view into: offscreen (colour + depth renderbuffers) or a given one (a window's)."""

    def __init__(self, ctx: moderngl.Context, width: int, height: int,
                 framebuffer: moderngl.Framebuffer | None = None) -> None:
        width, height = int(width), int(height)
        limit = ctx.info.get("GL_MAX_RENDERBUFFER_SIZE", 16384)
        if not (1 <= width <= limit and 1 <= height <= limit):
            raise InvalidValueError(f"render target {width} x {height} must be within 1..{limit} pixels a side")
        self.ctx, self.width, self.height = ctx, width, height
        self.owns_framebuffer = framebuffer is None
        self.framebuffer = framebuffer or ctx.framebuffer(
            color_attachments=[ctx.renderbuffer((width, height), 4)],
            depth_attachment=ctx.depth_renderbuffer((width, height)))

    def use(self) -> None:
        self.framebuffer.use()
        self.ctx.viewport = (0, 0, self.width, self.height)

    def read(self) -> np.ndarray:
        """The last frame as (height, width, 3) uint8, top row first."""
        data = self.framebuffer.read(components=3, dtype="f1")
        return np.frombuffer(data, np.uint8).reshape(self.height, self.width, 3)[::-1].copy()

    def release(self) -> None:
        if self.owns_framebuffer:
            self.framebuffer.release()


@dataclass
class View:
    """A camera, its target and its draw list; ``passes``: pass names drawn into it (None: every pass)."""

    name: str
    camera: Camera
    target: RenderTarget | None = None
    draw: DrawList = field(default_factory=DrawList)
    passes: tuple[str, ...] | None = None
    polygons: bool = True  # near agents as polygons in this view (else impostors at every distance)
    clear_colour: tuple[float, float, float] = SKY

    def draws(self, pass_name: str) -> bool:
        return self.target is not None and (self.passes is None or pass_name in self.passes)


@dataclass
class Views:
    """The world's views in drawing order (a resource); the first is the main view."""

    views: list[View] = field(default_factory=list)

    def add(self, view: View) -> View:
        if any(v.name == view.name for v in self.views):
            raise InvalidValueError(f"a view named {view.name!r} exists already")
        self.views.append(view)
        return view

    def remove(self, name: str) -> View:
        """Take the named view out (its target is not released)."""
        view = self[name]
        self.views.remove(view)
        return view

    def __iter__(self):
        return iter(self.views)

    def __getitem__(self, name: str) -> View:
        for v in self.views:
            if v.name == name:
                return v
        raise MissingResourceError(f"no view named {name!r}; views: {[v.name for v in self.views]}")

    @property
    def main(self) -> View:
        if not self.views:
            raise MissingResourceError("the world has no views")
        return self.views[0]

    def release(self) -> None:
        for v in self.views:
            if v.target is not None:
                v.target.release()
