"""ShadowHeights and ShadowCoverage: the buildings' shadow on the crowd (the thesis' shadow height map).

ShadowHeights (SAMPLE) keeps the world's
:class:`~engine.city.shadow_height.ShadowHeightMap` for the Sunlight's
direction, rebuilding it (the CPU sweep, or the GPU's shadow volumes) only
when the sun has moved. ShadowCoverage (SAMPLE) then writes every agent's
``shadow`` column (components/shadows.py) from it: the covered fraction of
its height and the shadow line (kernels.py; numpy reference beside it). The
impostor and polygon shaders remove the sun's direct light below the line.
A sun at or below the horizon gives everyone full cover (there is no direct
sun to take away, and no fake ground shadow is drawn).
"""

from __future__ import annotations

import numpy as np

from components.shadows import SHADOW
from engine.city.heightmap import Heightmap, LevelMap
from engine.city.model import City
from engine.city.shadow_height import ShadowHeightMap, render_shadow_heights, sweep_shadow_heights
from engine.errors import InvalidValueError
from engine.render.lighting import Sunlight
from engine.system import Phase, System
from systems.shadow_coverage.kernels import shadow_coverage

HEIGHT_TOLERANCE = 0.5  # m: cells within this of the agent's feet count as its level (as for the ambient map)
SPAN = 0.3  # m: either side of the axis where the line's slope is read (about a body's half-width)
PARTIAL = (0.05, 0.95)  # covered fractions between these are "partially covered"
BUILDERS = ("cpu", "gpu")


def classes(cover: np.ndarray) -> np.ndarray:
    """0 uncovered, 1 partially covered, 2 fully covered, from covered fractions (n,)."""
    cover = np.asarray(cover)
    return np.where(cover < PARTIAL[0], 0, np.where(cover > PARTIAL[1], 2, 1)).astype(np.int8)


class ShadowHeights(System):
    """Keep the ShadowHeightMap in step with the sun (``builder`` "cpu": the sweep; "gpu": shadow volumes)."""

    phase = Phase.SAMPLE
    needs = (Heightmap, Sunlight)
    needs_mut = (ShadowHeightMap,)

    def __init__(self, builder: str = "cpu", ctx=None) -> None:
        if builder not in BUILDERS:
            raise InvalidValueError(f"shadow height builder must be one of {BUILDERS}, got {builder!r}")
        self.builder, self.ctx = builder, ctx
        self.builds = 0

    def build(self, world) -> ShadowHeightMap:
        """The map for the world's sun now (the plugin inserts the first one)."""
        sun, hm = world.resource(Sunlight).direction, world.resource(Heightmap)
        self.builds += 1
        if self.builder == "gpu":
            return render_shadow_heights(world.resource(City), hm, sun, self.ctx)
        return sweep_shadow_heights(hm, sun)

    def run(self, dt: float) -> None:
        if not np.array_equal(self.world.resource(ShadowHeightMap).sun, self.world.resource(Sunlight).direction):
            self.world.insert(self.build(self.world))


class ShadowCoverage(System):
    """Fill ``shadow`` for every agent from the ShadowHeightMap (see the module docstring)."""

    phase = Phase.SAMPLE
    after = (ShadowHeights,)
    reads = ("position",)
    writes = (SHADOW.name,)
    needs = (Heightmap, Sunlight, ShadowHeightMap)

    def __init__(self, body: float = 1.75) -> None:
        if not (np.isfinite(body) and body > 0):
            raise InvalidValueError(f"body height must be > 0 m, got {body}")
        self.body = float(body)

    def run_if(self) -> bool:
        return self.world.agents.count > 0

    def run(self, dt: float) -> None:
        agents, world = self.world.agents, self.world
        out = agents["shadow"]
        if world.resource(Sunlight).direction[1] <= 0.0:
            out[:] = (1.0, self.body + 1.0, 0.0, 0.0)
            return
        tops, hm = world.resource(ShadowHeightMap), world.resource(Heightmap)
        if not tops.matches(hm):  # the kernel indexes both with one grid: a mismatch must never reach it
            raise InvalidValueError(f"the ShadowHeightMap ({tops.shape}, corner {tops.x0}, {tops.z0}, cell "
                                    f"{tops.cell}) is not on the Heightmap's grid ({hm.shape}, corner {hm.x0}, "
                                    f"{hm.z0}, cell {hm.cell})")
        shadow = LevelMap(tops.heights, hm.heights, float(hm.x0), float(hm.z0), float(hm.cell))
        shadow_coverage(agents["position"], shadow, HEIGHT_TOLERANCE, self.body, SPAN, out)
