"""Camera paths for headless runs: an orbit, the thesis' descending oval, a street walk; never inside a building.

The street walk (:class:`StreetWalk`, ``--path street``) is different: it
is built from the geometry heightmap, for any city. Cells at least
``STREET_CLEARANCE`` m from anything higher than 0.4 m form the streets;
in their largest connected region, ``STREET_STOPS`` stops spread by
farthest-point sampling (seeded; away from the map's border) are joined into a loop by shortest paths
over the cells (scipy's Dijkstra, each step weighted to keep to the
middle of the street), smoothed where the smoothing keeps 1 m from walls.
The eye walks the loop at ``STREET_EYE`` m over the ground, looking the
way it walks, at a target ``LOOK_AHEAD`` m ahead.

Paths are laid around the city's centre and scaled by its size. A
:class:`CameraGuide` then keeps the eye out of the geometry: the eye must be
at least ``CLEARANCE`` m above the highest point of the geometry heightmap
within ``REACH`` m of it (the near plane's corners fit inside that disc).
Where a path point is lower, the eye first slides in plan to the nearest
open spot at its height within ``SLIDE`` m (so the oval's street-level end
stays in the streets), else it is lifted. The target is raised onto the
geometry under it, and the eye is lifted further until nothing stands
between it and the target (sampled along the first 90% of the sight line),
so a frame shows what the path looks at, not a wall. Cells off the map
count as open ground.
"""

from __future__ import annotations

import math

import numpy as np

from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from engine.city.heightmap import Heightmap, clearance, nearest_walkable
from engine.errors import InvalidValueError
from engine.render.view import Camera

CLEARANCE = 2.0  # m above the highest geometry within REACH
REACH = 1.5      # m around the eye that must be clear
SLIDE = 30.0     # m the eye may move sideways to stay at its height
STREET_EYE = 1.7        # m over the ground: the street walk's eye height
STREET_CLEARANCE = 1.5  # m from any wall: the street walk's cells
STREET_STOPS = 6
LOOK_AHEAD = 12.0       # m along the walk
OPEN_HEIGHT = 0.4       # m: lower geometry (kerbs, steps, platforms) is walked over
MAX_GRAPH_CELLS = 250_000


def orbit_path(t: float, size: float) -> tuple[np.ndarray, np.ndarray]:
    """Eye and target at ``t`` in [0, 1): one turn around the city centre, 0.45 size out, 0.25 size up."""
    a = 2 * math.pi * t
    r = 0.45 * size
    return np.array([r * math.sin(a), 0.25 * size, r * math.cos(a)]), np.zeros(3)


def oval_path(t: float, size: float) -> tuple[np.ndarray, np.ndarray]:
    """An oval over the city that descends from high above to street level and looks ahead of itself."""
    a = 2 * math.pi * t
    eye = np.array([0.35 * size * math.sin(a), 2.0 + 0.3 * size * (1 - t) ** 2, 0.2 * size * math.cos(a)])
    ahead = np.array([0.35 * size * math.sin(a + 0.3), 0.0, 0.2 * size * math.cos(a + 0.3)])
    return eye, ahead


PATHS = {"orbit": orbit_path, "oval": oval_path}
PATH_NAMES = (*PATHS, "street")  # the street walk needs the city: StreetWalk


class StreetWalk:
    """A loop along a city's streets at eye height (see the module docstring)."""

    def __init__(self, heightmap: Heightmap, seed: int = 0) -> None:
        self.heightmap = heightmap
        room = clearance(heightmap, OPEN_HEIGHT)
        step = max(1, math.ceil(math.sqrt(room.size / MAX_GRAPH_CELLS)))
        room = room[::step, ::step]
        cell = heightmap.cell * step
        labels, count = ndimage.label(room >= STREET_CLEARANCE, structure=np.ones((3, 3)))
        if count == 0:
            raise InvalidValueError(f"no street {STREET_CLEARANCE} m from every wall in this city: no street walk")
        biggest = 1 + int(np.argmax(np.bincount(labels.ravel())[1:]))
        cells = np.argwhere(labels == biggest)
        node = np.full(room.shape, -1, np.int64)
        node[cells[:, 0], cells[:, 1]] = np.arange(len(cells))
        rows, cols, weights = [], [], []
        for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1)):
            i, j = cells[:, 0] + di, cells[:, 1] + dj
            ok = (i >= 0) & (i < room.shape[0]) & (j >= 0) & (j < room.shape[1])
            ok[ok] &= node[i[ok], j[ok]] >= 0
            a, b = node[cells[ok, 0], cells[ok, 1]], node[i[ok], j[ok]]
            middle = np.minimum(room[cells[ok, 0], cells[ok, 1]], room[i[ok], j[ok]])
            weights.append(math.hypot(di, dj) * cell * (1.0 + 4.0 / np.minimum(middle, 50.0)))
            rows.append(a)
            cols.append(b)
        graph = coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))),
                           shape=(len(cells), len(cells))).tocsr()
        stops = self._stops(cells, room.shape, np.random.default_rng(seed))
        route = []
        for a, b in zip(stops, np.roll(stops, -1)):
            _, previous = dijkstra(graph, directed=False, indices=int(b), return_predecessors=True)
            k, leg = int(a), []
            while k >= 0 and k != b:
                leg.append(k)
                k = int(previous[k])
            route += leg
        route = np.array(route or [int(stops[0])])
        x = heightmap.x0 + (cells[route, 1] * step + 0.5 * step) * heightmap.cell
        z = heightmap.z0 + (cells[route, 0] * step + 0.5 * step) * heightmap.cell
        self.points = self._smoothed(np.stack([x, z], axis=1), room, step)
        seg = np.linalg.norm(np.diff(np.vstack([self.points, self.points[:1]]), axis=0), axis=1)
        self.arc = np.concatenate([[0.0], np.cumsum(seg)])
        self.length = float(self.arc[-1])

    @staticmethod
    def _stops(cells: np.ndarray, shape: tuple[int, int], rng) -> np.ndarray:
        """Stops spread by farthest-point sampling over the cells at least 15% of the map inside its border
        (the outermost streets have the city on one side only), or over all cells if none is."""
        border = np.minimum(np.minimum(cells[:, 0], shape[0] - 1 - cells[:, 0]),
                            np.minimum(cells[:, 1], shape[1] - 1 - cells[:, 1]))
        inner = np.flatnonzero(border >= 0.15 * min(shape))
        pool = inner if len(inner) else np.arange(len(cells))
        first = int(pool[rng.integers(len(pool))])
        chosen = [first]
        dist = np.linalg.norm(cells[pool] - cells[first], axis=1)
        for _ in range(min(STREET_STOPS, len(pool)) - 1):
            chosen.append(int(pool[int(np.argmax(dist))]))
            dist = np.minimum(dist, np.linalg.norm(cells[pool] - cells[chosen[-1]], axis=1))
        return np.array(chosen)

    def _smoothed(self, points: np.ndarray, room: np.ndarray, step: int) -> np.ndarray:
        """A closed moving average over about 6 m, kept only where it stays 1 m from walls.

        Clearance changes by at most the distance moved, so a segment whose
        ends have clearance c0, c1 keeps min(c0, c1) - length / 2 all along;
        where that is under 1 m both ends go back to the route's own cells
        (whose steps, 1.5 m from walls, always pass)."""
        k = max(1, int(round(6.0 / (self.heightmap.cell * step))))
        if len(points) <= 2 * k:
            return points
        padded = np.vstack([points[-k:], points, points[:k]])
        kernel = np.ones(2 * k + 1) / (2 * k + 1)
        smooth = np.stack([np.convolve(padded[:, c], kernel, mode="valid") for c in range(2)], axis=1)
        cell = self.heightmap.cell * step
        i = np.clip(((smooth[:, 1] - self.heightmap.z0) / cell).astype(np.int64), 0, room.shape[0] - 1)
        j = np.clip(((smooth[:, 0] - self.heightmap.x0) / cell).astype(np.int64), 0, room.shape[1] - 1)
        keep = room[i, j] >= 1.0
        own = room[np.clip(((points[:, 1] - self.heightmap.z0) / cell).astype(np.int64), 0, room.shape[0] - 1),
                   np.clip(((points[:, 0] - self.heightmap.x0) / cell).astype(np.int64), 0, room.shape[1] - 1)]
        for _ in range(len(points)):
            out = np.where(keep[:, None], smooth, points)
            c = np.where(keep, room[i, j], own)
            length = np.linalg.norm(np.roll(out, -1, axis=0) - out, axis=1)
            bad = np.minimum(c, np.roll(c, -1)) - 0.5 * length < 1.0
            if not bad.any() or not keep.any():
                return out
            keep &= ~(bad | np.roll(bad, 1))
        return points

    def _at(self, s: float) -> np.ndarray:
        s = s % self.length if self.length > 0 else 0.0
        k = int(np.searchsorted(self.arc, s, side="right")) - 1
        k = min(max(k, 0), len(self.points) - 1)
        a, b = self.points[k], self.points[(k + 1) % len(self.points)]
        span = self.arc[k + 1] - self.arc[k]
        f = (s - self.arc[k]) / span if span > 0 else 0.0
        return a + f * (b - a)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Eye and target at ``t`` in [0, 1) of the loop."""
        here = self._at(t * self.length)
        heading = self._at(t * self.length + 2.0) - here  # the way it walks (the loop may double back later)
        norm = float(np.linalg.norm(heading))
        ahead = here + (heading / norm if norm > 1e-6 else np.array([1.0, 0.0])) * LOOK_AHEAD
        ground = float(self.heightmap.sample(np.array([here[0]]), np.array([here[1]]))[0])
        y = (ground if math.isfinite(ground) else 0.0) + STREET_EYE
        return np.array([here[0], y, here[1]]), np.array([ahead[0], y, ahead[1]])


class CameraGuide:
    """Keeps path points out of a city's geometry (see the module docstring)."""

    def __init__(self, heightmap: Heightmap) -> None:
        self.heightmap = heightmap
        self._street: StreetWalk | None = None
        heights = np.where(np.isfinite(heightmap.heights), heightmap.heights, 0.0).astype(np.float32)
        r = int(math.ceil(REACH / heightmap.cell))
        padded = np.pad(heights, r, constant_values=0.0)
        clear = heights.copy()
        nz, nx = heights.shape
        for di in range(-r, r + 1):
            for dj in range(-r, r + 1):
                if (di * di + dj * dj) * heightmap.cell ** 2 <= (REACH + heightmap.cell) ** 2:
                    np.maximum(clear, padded[r + di: r + di + nz, r + dj: r + dj + nx], out=clear)
        self.clear = Heightmap(clear, heightmap.x0, heightmap.z0, heightmap.cell)

    def street(self) -> StreetWalk:
        """The city's street walk, built at the first use."""
        if self._street is None:
            self._street = StreetWalk(self.heightmap)
        return self._street

    def clear_height(self, x: float, z: float) -> float:
        """Highest geometry within REACH of (x, z), m (0 off the map)."""
        h = float(self.clear.sample(np.array([x]), np.array([z]))[0])
        return h if math.isfinite(h) else 0.0

    def guard(self, eye: np.ndarray) -> np.ndarray:
        """``eye`` moved out of the geometry: slid in plan, or lifted."""
        eye = np.array(eye, np.float64)
        if eye[1] >= self.clear_height(eye[0], eye[2]) + CLEARANCE:
            return eye
        open_cells = self.clear.heights + CLEARANCE <= eye[1]
        if open_cells.any():
            x, z = nearest_walkable(self.clear, open_cells, np.array([eye[0]]), np.array([eye[2]]))[0]
            if math.hypot(x - eye[0], z - eye[2]) <= SLIDE and eye[1] >= self.clear_height(x, z) + CLEARANCE:
                eye[0], eye[2] = x, z
                return eye
        eye[1] = self.clear_height(eye[0], eye[2]) + CLEARANCE
        return eye

    def in_sight(self, eye: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Target raised onto the geometry under it; eye raised until the sight line to it is clear."""
        target = np.array(target, np.float64)
        ground = self.heightmap.sample(np.array([target[0]]), np.array([target[2]]))[0]
        target[1] = max(target[1], float(ground) if math.isfinite(ground) else 0.0)
        f = np.linspace(0.0, 0.9, 64)[1:]
        x, z = eye[0] + f * (target[0] - eye[0]), eye[2] + f * (target[2] - eye[2])
        h = self.heightmap.sample(x, z)
        h = np.where(np.isfinite(h), h, 0.0) + 0.5
        needed = float(((h - f * target[1]) / (1.0 - f)).max())
        eye = np.array(eye, np.float64)
        eye[1] = max(eye[1], needed)
        return eye, target


def path_point(path: str, t: float, bounds: np.ndarray, guide: CameraGuide | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """Eye and target of the named path at ``t`` over a city of ``bounds`` (x0, z0, x1, z1), outside buildings
    (the street walk needs ``guide``, whose heightmap it follows)."""
    if path == "street":
        if guide is None:
            raise InvalidValueError("the street walk needs the city's heightmap (a CameraGuide)")
        return guide.street().at(t)
    x0, z0, x1, z1 = (float(b) for b in bounds)
    centre = np.array([(x0 + x1) / 2, 0.0, (z0 + z1) / 2])
    eye, target = PATHS[path](t, max(x1 - x0, z1 - z0))
    eye, target = eye + centre, target + centre
    if guide is None:
        return eye, target
    return guide.in_sight(guide.guard(eye), target)


def place(camera: Camera, path: str, t: float, bounds: np.ndarray, guide: CameraGuide | None = None) -> None:
    """Move ``camera`` to point ``t`` of the named path (see :func:`path_point`)."""
    camera.eye, camera.target = path_point(path, t, bounds, guide)
