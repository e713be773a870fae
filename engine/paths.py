"""Where the engine keeps what it computes once: baked impostors, ambient maps, compiled kernels."""

from __future__ import annotations

import os
from pathlib import Path


def cache_dir() -> Path:
    """The cache folder: ``$THRONG_CACHE_DIR``, or ``~/.cache/throng``."""
    return Path(os.environ.get("THRONG_CACHE_DIR") or Path.home() / ".cache" / "throng")
