"""The GPU side of a scene (a resource): the context, the crowd's and the city's GPU state."""

from __future__ import annotations

from dataclasses import dataclass

import moderngl

from engine.render.city_gpu import CityGPU
from engine.render.crowd_gpu import CrowdGPU


@dataclass
class SceneGPU:
    """GL context, the crowd template's textures and programs, and the city mesh (None without a city)."""

    ctx: moderngl.Context
    crowd: CrowdGPU
    city: CityGPU | None = None

    def release(self) -> None:
        self.crowd.release()
        if self.city is not None:
            self.city.release()
