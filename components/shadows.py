"""The column of how the buildings' shadow covers an agent (filled by ShadowCoverage, read by the draw)."""

from __future__ import annotations

import numpy as np

from components.column import Column

SHADOW = Column("shadow", np.float32, (4,), (0.0, -1.0, 0.0, 0.0),
                "buildings' shadow on the agent: covered fraction of its height 0..1, the shadow line's height "
                "over the feet at its axis (m, clamped to -1..height+1) and the line's slope along x and z (m/m)")
