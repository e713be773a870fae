"""Columns of how an agent is lit (filled each frame by the lighting systems, read by the draw)."""

from __future__ import annotations

import numpy as np

from components.column import Column

AMBIENT = Column("ambient", np.float32, (), 1.0, "sky-view factor at the agent (scales the sky ambient), 0..1",
                 low=0.0, high=1.0)
LAMP_LIGHT = Column("lamp_light", np.float32, (3,), 0.0,
                    "sum over the point lights reaching the agent of att * (ambient + diffuse) * colour, RGB")
KEY_LIGHT_DIRECTION = Column("key_light_direction", np.float32, (3,), (0.0, 1.0, 0.0),
                             "unit direction from the agent's centre to its strongest point light (world axes)")
KEY_LIGHT_COLOUR = Column("key_light_colour", np.float32, (3,), 0.0,
                          "att * diffuse * colour of the agent's strongest point light, RGB (per-pixel lighting)")
LAMP_CODE = Column("lamp_code", np.int32, (3,), 0,
                   "the three above packed for the draw (engine/render/light_code.py): RGB9E5, RGB9E5, octahedral")
