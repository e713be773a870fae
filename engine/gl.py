"""OpenGL context and small helpers for moderngl.

A headless context comes from EGL (Mesa llvmpipe on machines without a
GPU); nothing is created at import time.
"""

from __future__ import annotations

import functools

import moderngl
import numpy as np

from engine.errors import EngineError


@functools.lru_cache(maxsize=1)
def headless_context() -> moderngl.Context:
    """The process-wide headless GL 3.3+ context (EGL first, then the platform default)."""
    errors = []
    for kwargs in ({"backend": "egl"}, {}):
        try:
            return moderngl.create_standalone_context(require=330, **kwargs)
        except Exception as exc:  # each backend fails in its own way when absent
            errors.append(f"{kwargs or 'default'}: {exc}")
    raise EngineError("no headless OpenGL 3.3 context could be created: " + "; ".join(errors))


def buffer_layout(program: moderngl.Program, attributes: list[tuple[str, str]], suffix: str = ""
                  ) -> tuple[str, list[str]]:
    """moderngl format and names of one interleaved buffer's ``attributes`` ((format, name), formats of 4-byte
    lanes such as "3f" or "1i") for ``program``: those it does not use (a shader or a hook may never read
    them, and the compiler drops them) become padding, so any program can share the buffer."""
    parts, names = [], []
    for fmt, name in attributes:
        if name in program:
            parts.append(fmt)
            names.append(name)
        else:
            parts.append(f"{4 * int(fmt[:-1])}x")
    return " ".join(parts) + suffix, names


def read_rgba8(fbo: moderngl.Framebuffer, attachment: int = 0) -> np.ndarray:
    """Colour attachment as (h, w, 4) uint8, row 0 at the bottom (GL order)."""
    w, h = fbo.size
    data = fbo.read(components=4, attachment=attachment, dtype="f1")
    return np.frombuffer(data, dtype=np.uint8).reshape(h, w, 4)


def read_depth(fbo: moderngl.Framebuffer) -> np.ndarray:
    """Depth attachment as (h, w) float32 window depth in [0, 1], row 0 at the bottom."""
    w, h = fbo.size
    data = fbo.read(components=1, attachment=-1, dtype="f4")
    return np.frombuffer(data, dtype=np.float32).reshape(h, w)
