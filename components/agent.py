"""Core agent columns that every world has.

Conventions (right-handed, Y up, metres, seconds): an agent stands at
``position`` and faces ``forward = (sin(heading), 0, cos(heading))``, i.e.
heading 0 looks along +Z and a positive heading turns towards +X (a rotation
about +Y).
"""

from __future__ import annotations

import numpy as np

from components.column import Column

POSITION = Column("position", np.float32, (3,), 0.0, "position of the feet in the scene frame, m (Y up)")
HEADING = Column("heading", np.float32, (), 0.0, "rotation about +Y from +Z towards +X, rad")

CORE_COLUMNS: tuple[Column, ...] = (POSITION, HEADING)
