"""Columns of how an agent looks."""

from __future__ import annotations

import numpy as np

from components.column import Column

PALETTE = Column("palette", np.int32, (), 0, "row of the crowd's palette table: one colour per region")
TEMPLATE = Column("template", np.int32, (), 0, "row of the crowd's templates (engine/render/templates.py): the body")
