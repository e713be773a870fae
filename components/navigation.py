"""Columns of agents that navigate a city."""

from __future__ import annotations

import numpy as np

from components.column import Column

BEARING = Column("bearing", np.float32, (), 0.0,
                 "the way the agent means to walk, rad from +Z towards +X: its goal's, turned at "
                 "NavigationSettings.turn_rate; the steps are planned along it (heading is the body's facing: "
                 "systems.facing)", derived_from="heading")
GOAL = Column("goal", np.int32, (), 0, "index of the agent's destination in the goal set (bounded by the plugin)",
              low=0)
STEP = Column("step", np.float32, (3,), 0.0, "displacement planned for this step, m (x, y, z)")
VELOCITY = Column("velocity", np.float32, (2,), 0.0,
                  "velocity averaged over about the last NavigationSettings.smoothing s, m/s (x, z)")
WAITED = Column("waited", np.float32, (), 0.0,
                "time walked slower than NavigationSettings.slow of the preferred speed, s", low=0.0)
STEERING = Column("steering", np.float32, (3,), 0.0,
                  "the last steering choice: cos and sin of the turn from the planned direction (> 0 to the right) "
                  "and the speed, m/s (what the next step speeds up from: NavigationSettings.relaxation); (0, 0, _): "
                  "no turn kept, steer afresh (NavigationSettings.resteer)")
MOVED = Column("moved", np.float32, (), 0.0, "distance walked in the last step, m")
ANIM_PHASE = Column("anim_phase", np.float32, (), 0.0, "walk-cycle phase in [0, 1), advanced by distance walked",
                    low=0.0, high=1.0)
