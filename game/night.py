"""The night scene: the sun below the horizon, street lamps along the building fronts, lanterns carried by agents.

`street_lamps` stands lamps on the kerb side of the streets: ground
cells 2.5 to 3.5 m (4-connected steps) from the nearest unwalkable cell (a building front, a
wall), thinned to a minimum spacing in random order (seeded), at
:data:`LAMP_HEIGHT`. Most are warm white; one in :data:`COLOURED_EVERY`
takes a colour from :data:`COLOURS`. :class:`CarriedLights` (SAMPLE, before
BinLights) moves a few lanterns with the agents who carry them. The lamps'
attenuation gives pools of light a few metres wide under them, dark
between: ``Kc = 1``, ``Kl = 0``, ``Kq`` for a 16 m range, diffuse 8 (the
range's 1/256 cutoff then falls where a lamp adds 0.03, about 4 levels of
255 on the street's albedo).
"""

from __future__ import annotations

import sys

import numpy as np

from engine.city.heightmap import Heightmap
from engine.render.lighting import Sunlight
from engine.render.lights import PointLights, attenuation_for_range
from engine.system import Phase, System
from engine.world import World
from systems.point_lights import BinLights

LAMP_HEIGHT = 4.0  # m
LAMP_RANGE = 16.0  # m
LAMP_DIFFUSE, LAMP_AMBIENT = 8.0, 0.4
WARM = (1.0, 0.82, 0.55)
COLOURS = ((0.35, 0.75, 1.0), (1.0, 0.35, 0.6), (0.45, 1.0, 0.5), (1.0, 0.55, 0.15))
COLOURED_EVERY = 8
LANTERN_HEIGHT = 1.3  # m over the carrier's feet
NIGHT_SKY = (0.02, 0.025, 0.05)  # the views' clear colour
NIGHT_SUN = Sunlight(direction=np.array([0.3, -0.35, 0.2]), colour=np.array([0.75, 0.72, 0.66]),
                     ambient=np.array([0.035, 0.04, 0.07]))


def _dilate(mask: np.ndarray, cells: int) -> np.ndarray:
    """``mask`` grown by ``cells`` 4-connected steps."""
    out = mask.copy()
    for _ in range(cells):
        p = np.pad(out, 1)
        out = p[1:-1, 1:-1] | p[:-2, 1:-1] | p[2:, 1:-1] | p[1:-1, :-2] | p[1:-1, 2:]
    return out


def street_lamps(hm: Heightmap, walkable: np.ndarray, rng: np.random.Generator, count: int = 1200,
                 spacing: float = 9.0) -> np.ndarray:
    """Up to ``count`` lamp positions (k, 3) along the building fronts, at least ``spacing`` m apart."""
    if count <= 0:
        return np.zeros((0, 3))
    blocked = ~walkable
    near, too_near = _dilate(blocked, max(1, round(3.5 / hm.cell))), _dilate(blocked, max(1, round(2.5 / hm.cell)))
    kerb = walkable & near & ~too_near & (np.abs(hm.heights) < 0.05)
    cells = np.flatnonzero(kerb.ravel())
    rng.shuffle(cells)
    xs, zs = hm.centres()
    nx = hm.shape[1]
    taken: dict[tuple[int, int], list[tuple[float, float]]] = {}
    out: list[tuple[float, float]] = []
    for c in cells:
        x, z = xs[c % nx], zs[c // nx]
        key = (int(x // spacing), int(z // spacing))
        if any((x - a) ** 2 + (z - b) ** 2 < spacing * spacing
               for di in (-1, 0, 1) for dj in (-1, 0, 1) for a, b in taken.get((key[0] + di, key[1] + dj), ())):
            continue
        taken.setdefault(key, []).append((x, z))
        out.append((x, z))
        if len(out) == count:
            break
    xz = np.array(out, np.float64).reshape(-1, 2)
    return np.stack([xz[:, 0], np.full(len(xz), LAMP_HEIGHT), xz[:, 1]], axis=1)


def lamp_colours(n: int) -> np.ndarray:
    colours = np.tile(np.asarray(WARM), (n, 1))
    coloured = np.arange(0, n, COLOURED_EVERY)
    colours[coloured] = np.asarray(COLOURS)[np.arange(len(coloured)) % len(COLOURS)]
    return colours


def add_street_lamps(lights: PointLights, positions: np.ndarray) -> np.ndarray:
    return lights.add(positions, lamp_colours(len(positions)), ambient=LAMP_AMBIENT, diffuse=LAMP_DIFFUSE, kc=1.0,
                      kl=0.0, kq=attenuation_for_range(LAMP_RANGE))


class CarriedLights(System):
    """Move lanterns with their carriers: light ``lights[k]`` follows agent ``carriers[k]`` (by id)."""

    phase = Phase.SAMPLE
    before = (BinLights,)
    reads = ("position",)
    needs_mut = (PointLights,)

    def __init__(self, carriers: np.ndarray, lights: np.ndarray) -> None:
        self.carriers, self.lights = np.asarray(carriers, np.int64), np.asarray(lights, np.int64)

    def run(self, dt: float) -> None:
        agents = self.world.agents
        alive = agents.is_alive(self.carriers)
        if not alive.any():
            return
        rows = agents.rows_of(self.carriers[alive])
        self.world.resource(PointLights).move(self.lights[alive], agents["position"][rows] + [0.0, LANTERN_HEIGHT, 0.0])


def light_the_night(world: World, lights: PointLights, lamps: int = 1200, lanterns: int = 24) -> None:
    """Fill ``lights`` with the night scene's street lamps and, once agents exist, lanterns (call after spawning)."""
    from systems.navigation import Walkable

    positions = street_lamps(world.resource(Heightmap), world.resource(Walkable).mask, world.rng, lamps)
    if len(positions) < lamps:
        print(f"throng: the kerbs of this city take {len(positions)} of the {lamps} street lamps asked for "
              f"(9 m apart)", file=sys.stderr)
    add_street_lamps(lights, positions)
    n = world.agents.count
    if lanterns and n:
        carriers = world.rng.choice(n, size=min(lanterns, n), replace=False)
        ids = world.agents.ids_of(carriers)
        at = world.agents["position"][carriers] + [0.0, LANTERN_HEIGHT, 0.0]
        index = lights.add(at, (1.0, 0.7, 0.35), ambient=0.2, diffuse=3.0, kc=1.0, kl=0.0,
                           kq=attenuation_for_range(8.0))
        world.add_system(CarriedLights(ids, index))
