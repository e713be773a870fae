"""Columns of walking agents."""

from __future__ import annotations

import numpy as np

from components.column import Column

SPEED = Column("speed", np.float32, (), 1.3, "preferred walking speed, m/s", low=0.0, high=15.0)
RADIUS = Column("radius", np.float32, (), 0.3, "body radius for collisions, m", low=0.0, high=5.0)
