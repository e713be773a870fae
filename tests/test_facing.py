"""Facing: bodies turn to the way they walk (systems.facing), kernel against its numpy reference and in a world."""

from __future__ import annotations

import math

import numpy as np
import pytest

from engine import SnapshotWarning, World
from engine.city.heightmap import Heightmap, walkable_mask
from engine.city.model import City
from engine.city.procedural import make_city
from engine.testing import drop_snapshot_column
from systems.facing import kernels, reference
from systems.navigation import NavigationPlugin
from systems.navigation_settings import NavigationSettings

TWO_PI = 2 * math.pi
SLOW, DRIFT = 0.4, 0.05


def circular(a, b) -> np.ndarray:
    """|a - b| the short way round, rad."""
    return np.abs(np.mod(np.asarray(a, np.float64) - np.asarray(b, np.float64) + math.pi, TWO_PI) - math.pi)


def face(heading, bearing, velocity, speed, max_turn):
    out = np.full(len(heading), np.nan, np.float32)
    kernels.face(np.asarray(heading, np.float32), np.asarray(bearing, np.float32),
                 np.asarray(velocity, np.float32).reshape(-1, 2), np.asarray(speed, np.float32), SLOW, DRIFT,
                 max_turn, out)
    return out


def test_direction_is_atan2_within_its_stated_bound():
    rng = np.random.default_rng(1)
    xz = np.concatenate([rng.normal(0, 1, (100_000, 2)) * 10.0 ** rng.uniform(-30, 30, (100_000, 1)),
                         [[1, 0], [0, 1], [-1, 0], [0, -1], [1, 1], [-1, 1], [1, -1], [-1, -1],
                          [-0.0, -1], [1e-300, 1], [1, 1e-300], [3e38, -3e38], [math.tan(math.pi / 8), 1]]])
    got = np.array([kernels.direction.py_func(float(x), float(z)) for x, z in xz[-13:]])
    assert circular(got, np.arctan2(xz[-13:, 0], xz[-13:, 1])).max() < 1e-8
    out = np.empty(len(xz))
    fill_directions(xz[:, 0].copy(), xz[:, 1].copy(), out)
    assert circular(out, np.arctan2(xz[:, 0], xz[:, 1])).max() < 1e-8
    assert (np.abs(out) <= math.pi).all()


def fill_directions(x, z, out):
    """The jitted ``direction`` over arrays (the kernel's inline helper, compiled as it runs there)."""
    import numba as nb

    @nb.njit(error_model="numpy")
    def run(x, z, out):
        for r in range(x.shape[0]):
            out[r] = kernels.direction(x[r], z[r])

    run(x, z, out)


def test_face_matches_the_reference_on_seeded_random_crowds():
    rng = np.random.default_rng(7)
    n = 50_000
    heading = rng.uniform(-20, 20, n).astype(np.float32)  # any value, far outside 0..2 pi too
    bearing = rng.uniform(0, TWO_PI, n).astype(np.float32)
    speed = rng.uniform(0.0, 2.0, n).astype(np.float32)
    velocity = (rng.normal(0, 1, (n, 2)) * rng.choice([0.0, 0.01, 0.3, 1.0], (n, 1))).astype(np.float32)
    for max_turn in (0.0, 0.2, 1.0, 10.0):
        got = face(heading, bearing, velocity, speed, max_turn)
        want = reference.face(heading, bearing, velocity, speed, SLOW, DRIFT, max_turn)
        assert got.dtype == np.float32 and ((got >= 0) & (got < TWO_PI)).all()
        assert circular(got, want).max() < 2e-6, max_turn


@pytest.mark.parametrize("n", [1, 7, kernels.BLOCK - 1, kernels.BLOCK, kernels.BLOCK + 1, 3 * kernels.BLOCK + 5])
def test_each_row_is_its_own_whatever_the_blocks(n):
    """The rows run in blocks of BLOCK (each a vectorised call on its slices): a crowd of any size gives each row
    what the same row gives alone, and the reference's value."""
    rng = np.random.default_rng(n)
    heading = rng.uniform(-7, 7, n).astype(np.float32)
    bearing = rng.uniform(0, TWO_PI, n).astype(np.float32)
    speed = rng.uniform(0.0, 2.0, n).astype(np.float32)
    velocity = (rng.normal(0, 1, (n, 2)) * rng.choice([0.0, 0.3, 1.0], (n, 1))).astype(np.float32)
    velocity[::5, 1] = np.nan
    got = face(heading, bearing, velocity, speed, 0.3)
    alone = [face(heading[r:r + 1], bearing[r:r + 1], velocity[r:r + 1], speed[r:r + 1], 0.3)[0]
             for r in range(0, n, max(1, n // 40))]
    np.testing.assert_array_equal(got[::max(1, n // 40)], alone)
    want = reference.face(heading, bearing, velocity, speed, SLOW, DRIFT, 0.3)
    assert circular(got, want).max() < 2e-6


def test_face_hard_cases():
    # walking along +X (pi / 2) fast; standing; wrap-around both ways; dt 0; a huge turn
    v = [[1.3, 0.0]]
    assert face([0.0], [0.0], v, [1.3], 0.1)[0] == pytest.approx(0.1)  # turns towards the walk, no further
    assert face([0.0], [0.0], v, [1.3], 100.0)[0] == pytest.approx(math.pi / 2, abs=1e-6)  # no overshoot
    assert face([2.0], [1.0], [[0.0, 0.0]], [1.3], 100.0)[0] == pytest.approx(1.0, abs=1e-6)  # standing: its bearing
    assert face([2.0], [1.0], [[0.3, 0.0]], [1.3], 100.0)[0] == pytest.approx(1.0, abs=1e-6)  # held up: too
    assert face([2.0], [1.0], [[0.04, 0.0]], [0.0], 100.0)[0] == pytest.approx(1.0, abs=1e-6)  # slower than drift
    # the short way across 0: 6.2 rad walking towards 0.1 turns up through 2 pi, and back the other way
    walk_at = [[math.sin(0.1), math.cos(0.1)]]
    assert face([6.2], [0.0], walk_at, [1.0], 0.05)[0] == pytest.approx(6.25, abs=1e-6)
    assert face([6.2], [0.0], walk_at, [1.0], 0.5)[0] == pytest.approx(0.1, abs=1e-6)
    assert face([0.1], [6.2], [[0.0, 0.0]], [1.0], 0.05)[0] == pytest.approx(0.05, abs=1e-6)
    assert face([0.01], [6.2], [[0.0, 0.0]], [1.0], 0.05)[0] == pytest.approx(TWO_PI - 0.04, abs=1e-5)
    # dt 0: only the wrapping; a heading just under 2 pi in float32 never comes back as 2 pi
    assert face([1.5], [0.0], v, [1.0], 0.0)[0] == np.float32(1.5)
    assert face([-1.0], [0.0], v, [1.0], 0.0)[0] == pytest.approx(TWO_PI - 1.0, abs=1e-6)
    under = np.nextafter(np.float32(TWO_PI), np.float32(0))
    assert 0.0 <= face([under], [0.0], [[0.0, 0.0]], [1.0], 0.0)[0] < TWO_PI
    # not finite: the velocity counts as standing, a bad target keeps the heading, a bad heading takes it
    assert face([2.0], [1.0], [[np.nan, 1.0]], [1.0], 100.0)[0] == pytest.approx(1.0, abs=1e-6)
    assert face([2.0], [1.0], [[np.inf, 1.0]], [1.0], 100.0)[0] == pytest.approx(1.0, abs=1e-6)
    assert face([2.0], [np.nan], [[0.0, 0.0]], [1.0], 100.0)[0] == pytest.approx(2.0, abs=1e-6)
    assert face([np.nan], [1.0], [[0.0, 0.0]], [1.0], 0.1)[0] == pytest.approx(1.0, abs=1e-6)
    assert face([np.inf], [np.nan], [[np.nan, 0.0]], [1.0], 0.1)[0] == 0.0
    assert face([], [], np.zeros((0, 2)), [], 0.1).shape == (0,)


def test_face_refuses_arrays_of_other_lengths_before_reading_a_row():
    from engine import InvalidValueError

    good = (np.zeros(4, np.float32), np.zeros(4, np.float32), np.zeros((4, 2), np.float32), np.ones(4, np.float32))
    for k, short in enumerate((np.zeros(3, np.float32), np.zeros(3, np.float32), np.zeros((3, 2), np.float32),
                               np.ones(3, np.float32))):
        args = list(good)
        args[k] = short
        with pytest.raises(InvalidValueError, match="one length"):
            kernels.face(*args, SLOW, DRIFT, 0.1, np.zeros(4, np.float32))
    with pytest.raises(InvalidValueError, match="one length"):
        kernels.face(*good, SLOW, DRIFT, 0.1, np.zeros(3, np.float32))
    with pytest.raises(InvalidValueError, match="one length"):
        kernels.face(*good[:2], np.zeros((4, 3), np.float32), good[3], SLOW, DRIFT, 0.1, np.zeros(4, np.float32))


def corridor(settings):
    heights = np.zeros((40, 40), np.float32)
    heights[20, :30] = 5.0  # a wall at z = 10..10.5 from x = 0 to 15; the way round is at x > 15
    hm = Heightmap(heights, 0.0, 0.0, 0.5)
    walk = walkable_mask(hm, settings.max_step)
    i, j = np.argwhere(walk)[-1]
    world = World(seed=0)
    plugin = NavigationPlugin(city=City([], [], [0, 0, 20, 20]), heightmap=hm,
                              goal_points=np.array([[(j + 0.5) * 0.5, (i + 0.5) * 0.5]]), settings=settings)
    world.add_plugin(plugin)
    return world


def test_a_body_faces_the_way_it_slides_along_a_wall_not_its_bearing():
    """Its bearing held on +Z (turn_rate ~0) into a wall, an agent slides along the wall towards its end: its
    heading follows the walked direction (within 0.2 rad once it has walked so for half a second), its bearing
    stays put, and standing again at the end it faces its bearing once more."""
    world = corridor(NavigationSettings(turn_rate=1e-6, probe=0.5))
    world.spawn(1, position=[[10.0, 0.0, 8.5]], bearing=0.0, heading=0.0, speed=1.3, goal=0)
    sliding = 0
    for _ in range(150):
        world.step(1 / 30)
        vx, vz = world.agents["velocity"][0].astype(np.float64)
        walked = math.atan2(vx, vz)
        if math.hypot(vx, vz) > 0.6 and circular(walked, 0.0) > 0.6:
            sliding += 1
            if sliding > 15:
                assert circular(world.agents["heading"][0], walked) < 0.2
        assert world.agents["bearing"][0] == pytest.approx(0.0, abs=1e-3)
    assert sliding > 15, "the agent slid along the wall"
    world.agents["velocity"] = 0.0
    world.agents["speed"] = 0.0
    for _ in range(30):
        world.step(1 / 30)
    assert circular(world.agents["heading"][0], world.agents["bearing"][0]) < 1e-5
    world.close()


def test_the_crowd_moves_the_same_whatever_its_headings():
    """Only the renderers read ``heading``: two crowds of one seed, one with its headings scrambled before
    every step, walk to the same positions bit for bit; the plugin spawns bodies facing their bearing."""
    city = make_city(seed=1, size=120.0)
    positions = []
    for scramble in (False, True):
        world = World(seed=3, capacity=400)
        plugin = NavigationPlugin(city=city)
        world.add_plugin(plugin)
        plugin.spawn(world, 400)
        np.testing.assert_array_equal(world.agents["heading"], world.agents["bearing"])
        rng = np.random.default_rng(0)
        for _ in range(90):
            if scramble:
                world.agents["heading"] = rng.uniform(-10, 10, 400).astype(np.float32)
            world.step(1 / 30)
        heading = world.agents["heading"]
        assert ((heading >= 0) & (heading < TWO_PI)).all()
        positions.append(world.agents["position"].copy())
        world.close()
    np.testing.assert_array_equal(positions[0], positions[1])


def test_non_finite_bearings_and_headings_written_mid_run_recover():
    """A NaN bearing (the goals system brings it back into 0..2 pi, then turns it to the goal) and an infinite
    heading (Facing gives it its target at once) written into a walking crowd: one step later every angle is
    finite and in range, and the crowd walks on."""
    world = World(seed=0, capacity=50)
    plugin = NavigationPlugin(city=make_city(seed=1, size=120.0))
    world.add_plugin(plugin)
    plugin.spawn(world, 50)
    for _ in range(10):
        world.step(1 / 30)
    world.agents["bearing"][:5] = np.nan
    world.agents["heading"][5:10] = np.inf
    world.agents["heading"][10:12] = np.nan
    world.step(1 / 30)
    for column in ("bearing", "heading"):
        angle = world.agents[column]
        assert (np.isfinite(angle) & (angle >= 0) & (angle < TWO_PI)).all(), column
    before = world.agents["position"].copy()
    for _ in range(10):
        world.step(1 / 30)
    assert np.isfinite(world.agents["position"]).all()
    assert (np.linalg.norm(world.agents["position"][:12] - before[:12], axis=1) > 0).sum() >= 10, "they walk on"
    world.close()


def test_a_crowd_saved_before_the_bearing_column_loads_with_its_headings_as_bearings(tmp_path):
    """A snapshot from before ``bearing`` existed (7df8932: heading was then the way planned) loads into a
    navigation world with a SnapshotWarning, each bearing its heading, and the crowd walks on from there just
    as the same crowd saved with its bearings does."""
    worlds = []
    for _ in range(3):
        world = World(seed=0, capacity=40)
        plugin = NavigationPlugin(city=make_city(seed=1, size=120.0))
        world.add_plugin(plugin)
        worlds.append((world, plugin))
    world, plugin = worlds[0]
    plugin.spawn(world, 40)
    for _ in range(20):
        world.step(1 / 30)
    world.agents["heading"] = world.agents["bearing"]  # as an older engine kept them: one angle
    world.save(tmp_path / "now.npz")
    world.save(tmp_path / "old.npz")
    drop_snapshot_column(tmp_path / "old.npz", "bearing")
    old, now = worlds[1][0], worlds[2][0]
    with pytest.warns(SnapshotWarning, match="no column 'bearing'.*taken from 'heading'"):
        old.load(tmp_path / "old.npz")
    now.load(tmp_path / "now.npz")
    np.testing.assert_array_equal(old.agents["bearing"], world.agents["bearing"])
    assert old.state_hash() == now.state_hash()
    for _ in range(10):
        old.step(1 / 30)
        now.step(1 / 30)
    assert old.state_hash() == now.state_hash()
    for w, _ in worlds:
        w.close()
