"""A small mesh drawn once per instance row: what a plugin's pass needs to mark each selected agent.

The program reads the shape's vertices as ``shape_vertex`` (vec3, in the
agent's frame, metres) and any instance attribute as ``in_<name>`` (the
world's :class:`InstanceLayout`; unused ones are skipped). The instance
buffer grows by doubling; nothing is made per frame otherwise.
"""

from __future__ import annotations

import moderngl
import numpy as np

from engine.camera import gl_bytes
from engine.render.instances import InstanceLayout
from engine.render.view import Camera


class InstancedShape:
    """``vertices`` (k, 3) float32 drawn with ``mode`` for every row given to :meth:`draw`."""

    def __init__(self, ctx: moderngl.Context, program: moderngl.Program, vertices: np.ndarray,
                 layout: InstanceLayout, mode: int = moderngl.TRIANGLE_STRIP) -> None:
        self.ctx, self.program, self.layout, self.mode = ctx, program, layout, mode
        self.shape = ctx.buffer(np.ascontiguousarray(vertices, np.float32).tobytes())
        self.capacity, self.instances, self.vao = 0, None, None

    def draw(self, rows: np.ndarray, camera: Camera) -> None:
        """Draw the shape for instance ``rows`` (m, lanes) float32 seen by ``camera``."""
        if len(rows) == 0:
            return
        if len(rows) > self.capacity:
            self.release_instances()
            self.capacity = max(len(rows), 2 * self.capacity, 256)
            self.instances = self.ctx.buffer(reserve=self.capacity * self.layout.floats * 4, dynamic=True)
            fmt, names = self.layout.vao_format(self.program)
            self.vao = self.ctx.vertex_array(self.program, [(self.shape, "3f", "shape_vertex"),
                                                            (self.instances, fmt, *names)])
        self.instances.write(np.ascontiguousarray(rows, np.float32).tobytes())
        self.program["view_proj"].write(gl_bytes(camera.view_proj_rel()))
        self.vao.render(self.mode, instances=len(rows))

    def release_instances(self) -> None:
        for obj in (self.vao, self.instances):
            if obj is not None:
                obj.release()

    def release(self) -> None:
        self.release_instances()
        self.shape.release()
