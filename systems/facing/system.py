"""Facing: each body turns towards the way it walks.

The navigation systems plan along an agent's ``bearing`` (its goal's
way, which the goals system turns and the wall avoidance tests); the
steps they accept may go elsewhere: a side-step round someone coming the
other way, a slide along a wall, a push out of a crowd spawned in one
spot. ``heading`` is what the renderers draw the body by (the impostor's
view, its shadows), so it follows the walked direction instead: the
direction of the smoothed ``velocity`` (locomotion's, about the last
``NavigationSettings.smoothing`` s) while the agent walks faster than
``NavigationSettings.slow`` of its preferred speed (and than
:data:`systems.goals.system.MIN_DRIFT`), else its bearing, so an agent
held up in a queue or jostled on the spot faces where it is going, not
its jostle. It turns at most ``NavigationSettings.face_rate`` rad/s.
The motion does not read ``heading``: the crowd moves the same with or
without this system.
"""

from __future__ import annotations

import numpy as np

from engine.system import Phase, System
from systems.facing.kernels import face
from systems.goals.system import MIN_DRIFT
from systems.locomotion import Locomotion
from systems.navigation_settings import NavigationSettings


class Facing(System):
    """Turn each body towards its walked direction (its bearing while held up)."""

    phase = Phase.SIMULATE
    after = (Locomotion,)
    reads = ("heading", "bearing", "velocity", "speed")
    writes = ("heading",)
    needs = (NavigationSettings,)

    def setup(self, world) -> None:
        self._out = np.zeros(0, np.float32)

    def run_if(self) -> bool:
        return self.world.agents.count > 0

    def run(self, dt: float) -> None:
        agents, s = self.world.agents, self.world.resource(NavigationSettings)
        if self._out.size < agents.count:
            self._out = np.zeros(agents.capacity, np.float32)
        out, heading = self._out[: agents.count], agents["heading"]
        face(heading, agents["bearing"], agents["velocity"], agents["speed"], float(s.slow), float(MIN_DRIFT),
             float(s.face_rate * s.clamp_dt(dt)), out)
        heading[:] = out
