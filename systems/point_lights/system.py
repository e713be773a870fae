"""LightGather: the point lights reaching each agent, summed into per-agent columns every frame.

BinLights bins the lights again whenever they changed (they may move every
frame) into the world's :class:`~engine.render.light_grid.LightGrid`
(see engine/render/light_grid.py); LightGather then sums, per agent (numba, in
parallel), ``lamp_light``, ``key_light_direction`` and ``key_light_colour``
(see components/lighting.py), and their packing for the draw, ``lamp_code``.
The result differs from the
all-lights sum only by the contributions beyond each light's range
(``systems/point_lights/reference.py`` computes both; the tests hold the
kernel to it).
"""

from __future__ import annotations

import numpy as np

from components.lighting import KEY_LIGHT_COLOUR, KEY_LIGHT_DIRECTION, LAMP_CODE, LAMP_LIGHT
from engine.render.light_grid import LightBins, LightGrid
from engine.render.lights import PointLights
from engine.system import Phase, System
from systems.point_lights.kernels import gather_lights


def gather(position: np.ndarray, lift: float, bins: LightBins, lamps: np.ndarray, key_direction: np.ndarray,
           key_colour: np.ndarray, code: np.ndarray | None = None) -> None:
    """Fill the per-agent arrays for feet ``position`` (n, 3) from binned lights (``code``: their packing)."""
    if code is None:
        code = np.zeros((len(position), 3), np.int32)
    gather_lights(position, float(lift), bins.kernel, lamps, key_direction, key_colour, code)


class BinLights(System):
    """Bin the point lights into the LightGrid when they changed since the last binning."""

    phase = Phase.SAMPLE
    needs = (PointLights,)
    needs_mut = (LightGrid,)

    def run(self, dt: float) -> None:
        self.world.resource(LightGrid).update(self.world.resource(PointLights))


class LightGather(System):
    """Sum the point lights on every agent (see the module docstring); ``lift``: evaluation height over the feet."""

    phase = Phase.SAMPLE
    after = (BinLights,)
    reads = ("position",)
    writes = (LAMP_LIGHT.name, KEY_LIGHT_DIRECTION.name, KEY_LIGHT_COLOUR.name, LAMP_CODE.name)
    needs = (LightGrid,)

    def __init__(self, lift: float = 0.9) -> None:
        self.lift = float(lift)

    def run_if(self) -> bool:
        return self.world.agents.count > 0

    def run(self, dt: float) -> None:
        agents = self.world.agents
        gather(agents["position"], self.lift, self.world.resource(LightGrid).bins, agents["lamp_light"],
               agents["key_light_direction"], agents["key_light_colour"], agents["lamp_code"])
