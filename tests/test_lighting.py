"""Lighting: the ambient map (sky-view factor), point lights, the gather, the plugin and the lit frames.

Kernels against their references (seeded random data and the hard cases),
the sky-view factor against exact values and against rays cast on the
building prisms, the lights' validation, and GL frames that must show a
lamp's pool and agree between polygons and impostors.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from engine import InvalidValueError, World
from engine.character.procedural import WalkerSpec, make_walker
from engine.city.heightmap import Heightmap, LevelMap, rasterise_footprints
from engine.city.model import City
from engine.city.sky_view import (AmbientMap, cached_ambient_map, content_key, sky_view_factor, sky_view_of_prisms,
                                  sky_view_reference)
from engine.impostor.baker import BakeParams, bake
from engine.impostor.layouts import LatLongLayout
from engine.render.crowd import RenderSettings
from engine.render.frame import Views
from engine.render.light_grid import LightBins
from engine.render.lighting import Sunlight
from engine.render.lighting_gpu import LightingSettings
from engine.render.lights import CUTOFF, PointLights, attenuation_for_range, light_range
from engine.render.view import Camera
from game.night import NIGHT_SUN, street_lamps
from systems.ambient_light.kernels import lookup_ambient
from systems.ambient_light.reference import lookup_reference
from systems.lighting import LightingPlugin
from systems.navigation import NavigationPlugin, Walkable
from systems.point_lights import gather
from systems.point_lights.reference import gather_reference
from systems.rendering import RenderPlugin, main_view


def rect(x0, z0, x1, z1):
    return np.array([[x0, z0], [x1, z0], [x1, z1], [x0, z1]], float)


# -- sky-view factor -------------------------------------------------------------------------------------
def test_the_hull_sweep_matches_the_scanning_reference_on_random_heights():
    rng = np.random.default_rng(3)
    for shape in ((23, 31), (40, 9), (1, 17), (12, 1)):
        heights = rng.uniform(0, 12, shape) * (rng.random(shape) < 0.35)
        hm = Heightmap(heights, -5.0, 3.0, 0.5)
        for directions in (4, 16, 7):
            fast, slow = sky_view_factor(hm, directions), sky_view_reference(hm, directions)
            assert np.abs(fast - slow).max() < 1e-5, (shape, directions)


def canyon(width, height, cell=0.5, length=300.0):
    n = int(length / cell)
    x = (np.arange(n) + 0.5) * cell - length / 2
    heights = np.where(np.abs(x)[None, :] > width / 2, height, 0.0) * np.ones((n, 1))
    return Heightmap(heights, -length / 2, -length / 2, cell), x


@pytest.mark.parametrize("width,height", [(10.0, 10.0), (8.0, 20.0), (20.0, 5.0)])
def test_sky_view_on_an_infinite_canyon_floor_matches_the_exact_value(width, height):
    hm, x = canyon(width, height)
    value = sky_view_factor(hm)[hm.shape[0] // 2, np.argmin(np.abs(x))]
    exact = 1.0 / math.sqrt(1.0 + (2.0 * height / width) ** 2)
    assert abs(value - exact) <= 0.02


def test_sky_view_beside_one_infinite_wall_matches_the_exact_value():
    length, cell, height = 300.0, 0.5, 12.0
    n = int(length / cell)
    x = (np.arange(n) + 0.5) * cell - length / 2
    hm = Heightmap(np.where(x[None, :] < 0, height, 0.0) * np.ones((n, 1)), -length / 2, -length / 2, cell)
    values = sky_view_factor(hm)[n // 2]
    errors = []
    for distance in (0.75, 2.25, 5.25, 10.25, 30.25):
        j = int(np.argmin(np.abs(x - distance)))
        exact = (1.0 + 1.0 / math.sqrt(1.0 + (height / x[j]) ** 2)) / 2.0
        errors.append(abs(values[j] - exact))
    assert np.mean(errors) <= 0.02 and max(errors) <= 0.03, errors


def square_city():
    """An open 40 m square with four 15 m buildings round it, and a 12 m courtyard inside an 18 m block."""
    square = [rect(-40, -40, 40, -20), rect(-40, 20, 40, 40), rect(-40, -20, -20, 20), rect(20, -20, 40, 20)]
    yard = [rect(60, -15, 90, -6), rect(60, 6, 90, 15), rect(60, -6, 69, 6), rect(81, -6, 90, 6)]
    return City(square + yard, [15.0] * 4 + [18.0] * 4, [-50, -50, 100, 50])


@pytest.mark.parametrize("where", ["square", "courtyard"])
def test_sky_view_matches_rays_cast_on_the_exact_building_prisms(where):
    city = square_city()
    hm = rasterise_footprints(city, 0.5)
    values = sky_view_factor(hm)
    xs, zs = hm.centres()
    lo, hi = ((-19.0, -19.0), (19.0, 19.0)) if where == "square" else ((69.5, -5.5), (80.5, 5.5))
    jx = np.flatnonzero((xs > lo[0]) & (xs < hi[0]))[::3]
    iz = np.flatnonzero((zs > lo[1]) & (zs < hi[1]))[::3]
    points = np.array([(xs[j], zs[i]) for i in iz for j in jx])
    truth = sky_view_of_prisms(city.footprints, city.heights, points)
    ours = np.array([values[i, j] for i in iz for j in jx])
    error = np.abs(ours - truth)
    print(f"{where}: {len(points)} points, mean |error| {error.mean():.4f}, max {error.max():.4f}, "
          f"truth {truth.min():.2f}..{truth.max():.2f}")
    assert error.mean() <= 0.02 and error.max() <= 0.06


def test_alleys_are_darker_than_squares_and_roofs_are_open():
    city = square_city()
    hm = rasterise_footprints(city, 0.5)
    values = sky_view_factor(hm)
    at = lambda x, z: values[hm.cell_of(x, z)[0], hm.cell_of(x, z)[1]]  # noqa: E731
    assert at(75.0, 0.0) < at(0.0, 0.0)  # the courtyard is darker than the open square
    assert at(0.0, 30.0) > 0.99  # a roof sees the whole sky
    wall = (1 + 1 / math.sqrt(1 + (15.0 / 5.0) ** 2)) / 2  # 5 m from an infinite 15 m wall; ours is 80 m long
    assert wall - 0.02 < at(0.0, -45.0) < wall + 0.1


def test_a_city_with_no_buildings_and_a_one_cell_city_are_open_sky():
    assert np.all(sky_view_factor(Heightmap(np.zeros((30, 20)), 0, 0, 1.0)) == 1.0)
    assert sky_view_factor(Heightmap(np.full((1, 1), 7.0), 0, 0, 1.0))[0, 0] == 1.0


def test_bad_heightmaps_and_direction_counts_are_refused():
    with pytest.raises(InvalidValueError, match="non-finite"):
        sky_view_factor(Heightmap(np.array([[0.0, np.inf]]), 0, 0, 1.0))
    with pytest.raises(InvalidValueError, match="directions"):
        sky_view_factor(Heightmap(np.zeros((3, 3)), 0, 0, 1.0), 2)


def test_the_ambient_map_is_cached_by_the_heightmaps_content(tmp_path):
    hm = rasterise_footprints(square_city(), 1.0)
    first = cached_ambient_map(hm, folder=tmp_path)
    files = list(tmp_path.glob("ambient-*.npy"))
    assert len(files) == 1 and content_key(hm, 16) in files[0].name
    again = cached_ambient_map(hm, folder=tmp_path)
    assert np.array_equal(first.values, again.values)
    files[0].write_bytes(b"not a numpy file")  # a bad cache file is computed again and replaced
    assert np.array_equal(cached_ambient_map(hm, folder=tmp_path).values, first.values)
    other = Heightmap(hm.heights * 2, hm.x0, hm.z0, hm.cell)
    assert content_key(other, 16) != content_key(hm, 16)


# -- ambient lookup ----------------------------------------------------------------------------------------
def test_the_ambient_lookup_matches_its_reference_with_heights_and_edges():
    rng = np.random.default_rng(5)
    values = rng.uniform(0, 1, (14, 17)).astype(np.float32)
    heights = np.where(rng.random((14, 17)) < 0.3, 6.0, 0.0).astype(np.float32)
    x0, z0, cell = -3.0, 2.0, 0.5
    n = 600
    xz = rng.uniform([x0 - 1, z0 - 1], [x0 + 17 * cell + 1, z0 + 14 * cell + 1], (n, 2))
    i, j = np.clip(((xz[:, 1] - z0) / cell).astype(int), 0, 13), np.clip(((xz[:, 0] - x0) / cell).astype(int), 0, 16)
    y = heights[i, j] + rng.uniform(-0.2, 0.2, n)
    position = np.stack([xz[:, 0], y, xz[:, 1]], axis=1).astype(np.float32)
    position[:8, 0] = x0 + cell * np.arange(8)  # exactly on cell edges
    position[8] = (np.nan, 0.0, 3.0)
    out = np.zeros(n, np.float32)
    lookup_ambient(position, LevelMap(values, heights, x0, z0, cell), 0.5, 1.0, out)
    expected = lookup_reference(position, values, heights, x0, z0, cell, 0.5, 1.0)
    assert np.abs(out - expected).max() < 1e-6
    assert out[8] == 1.0 and np.isfinite(out).all()
    px, pz = position[:, 0].astype(float), position[:, 2].astype(float)
    off = (px < x0) | (pz < z0) | (px >= x0 + 17 * cell) | (pz >= z0 + 14 * cell)
    assert off.any() and np.all(out[off] == 1.0)  # outside the map: open sky


def test_an_agent_on_a_roof_edge_reads_the_roof_not_the_street():
    values = np.array([[0.2, 1.0]], np.float32)
    heights = np.array([[0.0, 10.0]], np.float32)
    on_roof = np.array([[1.05, 10.0, 0.5]], np.float32)  # a quarter cell from the edge, bilinear would mix
    in_street = np.array([[0.95, 0.0, 0.5]], np.float32)
    out = np.zeros(1, np.float32)
    ambient = LevelMap(values, heights, 0.0, 0.0, 1.0)
    lookup_ambient(on_roof, ambient, 0.5, 1.0, out)
    assert out[0] == pytest.approx(1.0)
    lookup_ambient(in_street, ambient, 0.5, 1.0, out)
    assert out[0] == pytest.approx(0.2)
    with pytest.raises(InvalidValueError, match="not of one shape"):  # refused before any cell is read
        lookup_ambient(in_street, LevelMap(values, heights[:, :1], 0.0, 0.0, 1.0), 0.5, 1.0, out)


def test_ambient_lookup_runs_in_the_chain_and_darkens_the_alley_agent():
    city = square_city()
    world = World(seed=0, capacity=4)
    nav = NavigationPlugin(city=city)
    world.add_plugin(nav)
    world.add_plugin(LightingPlugin(lamps=False))
    nav.place(world, np.array([[75.0, 0.0], [0.0, 0.0]]))
    world.step(0.0)
    ambient = world.agents["ambient"]
    assert ambient[0] < ambient[1] < 1.0 and ambient[0] < 0.6
    world.close()


# -- point lights ----------------------------------------------------------------------------------------------
def test_light_ranges_are_where_the_attenuation_reaches_the_cutoff():
    kc, kl, kq = np.array([1.0, 1.0, 2.0, 300.0, 1.0]), np.array([0.0, 0.5, 0.1, 0.0, 0.0]), \
        np.array([0.3, 0.0, 0.2, 1.0, 0.0])
    r = light_range(kc, kl, kq)
    finite = np.isfinite(r) & (r > 0)
    rf = r[finite]
    assert np.allclose(1.0 / (kc[finite] + kl[finite] * rf + kq[finite] * rf * rf), CUTOFF)
    assert r[3] == 0.0 and r[4] == np.inf  # Kc alone below the cutoff; a light that never fades
    assert light_range(1.0, 0.0, attenuation_for_range(16.0)) == pytest.approx(16.0)


@pytest.mark.parametrize("bad,match", [
    ({"kc": 0.0}, "Kc must be > 0"), ({"kc": -1.0}, "Kc must be > 0"), ({"kl": -0.1}, "Kl must be >= 0"),
    ({"kq": -2.0}, "Kq must be >= 0"), ({"position": [[np.nan, 0, 0]]}, "position must be finite"),
    ({"position": [[0, np.inf, 0]]}, "position must be finite"), ({"colour": (1, -1, 0)}, "colour must be >= 0"),
    ({"diffuse": np.inf}, "diffuse must be finite"), ({"position": [[0, 0]]}, "must be"),
])
def test_bad_lights_are_refused_and_the_set_is_unchanged(bad, match):
    lights = PointLights()
    lights.add([[1.0, 2.0, 3.0]])
    args = {"position": [[0.0, 1.0, 0.0], [2.0, 1.0, 0.0]], **bad}
    with pytest.raises(InvalidValueError, match=match):
        lights.add(**args)
    assert lights.count == 1 and lights.version == 1
    with pytest.raises(InvalidValueError):
        lights.move([0], [[np.nan, 0, 0]])
    with pytest.raises(InvalidValueError):
        lights.move([3], [[0, 0, 0]])
    assert np.array_equal(lights.position, [[1.0, 2.0, 3.0]])


def the_gather(position, lights, lift=0.9):
    n = len(position)
    out = [np.zeros((n, 3), np.float32) for _ in range(3)]
    gather(position, lift, LightBins(lights), *out)
    return out, gather_reference(position, lift, lights.packed())


def check_against_reference(position, lights, lift=0.9):
    (lamps, direction, colour), ref = the_gather(position, lights, lift)
    assert np.isfinite(lamps).all() and np.isfinite(direction).all() and np.isfinite(colour).all()
    slack = 2e-5 * np.maximum(ref["lamps"], 1.0)
    assert np.all(np.abs(lamps - ref["lamps"]) <= ref["left_out"] + slack)  # only what the cutoff leaves out
    assert np.abs(colour - ref["key_colour"]).max() <= 1e-4 * max(1.0, float(ref["key_colour"].max()))
    lit = np.linalg.norm(ref["key_colour"], axis=1) > 1e-4
    assert np.abs(direction[lit] - ref["key_direction"][lit]).max(initial=0) < 1e-3
    return lamps, ref


def test_the_gather_matches_the_reference_on_spread_and_clustered_lights():
    rng = np.random.default_rng(11)
    lights = PointLights()
    lights.add(np.c_[rng.uniform(0, 120, 300), rng.uniform(1, 6, 300), rng.uniform(0, 120, 300)],
               colour=rng.uniform(0, 1, (300, 3)), ambient=rng.uniform(0, 0.3, 300), diffuse=rng.uniform(0.5, 4, 300),
               kc=rng.uniform(0.5, 2, 300), kl=rng.uniform(0, 0.5, 300), kq=rng.uniform(0.05, 2, 300))
    lights.add(rng.normal([60, 3, 60], 1.5, (200, 3)), kq=attenuation_for_range(10.0))  # a cluster
    position = np.c_[rng.uniform(-20, 140, 1500), rng.uniform(0, 3, 1500), rng.uniform(-20, 140, 1500)]
    lamps, ref = check_against_reference(position.astype(np.float32), lights)
    error = np.abs(lamps - ref["lamps"])
    print(f"spread + clustered: mean |error| {error.mean():.2e}, max {error.max():.2e} "
          f"(max left out by the cutoff {ref['left_out'].max():.2e})")


def test_ten_thousand_lights_on_one_spot_and_lights_on_bin_edges():
    rng = np.random.default_rng(2)
    lights = PointLights()
    lights.add(np.tile([10.0, 3.0, 10.0], (10_000, 1)), kq=attenuation_for_range(8.0))
    position = np.c_[rng.uniform(0, 20, 400), np.zeros(400), rng.uniform(0, 20, 400)].astype(np.float32)
    lamps, _ = check_against_reference(position, lights)
    assert lamps.max() > 100  # ten thousand of them add up, finitely
    edges = PointLights()
    edges.add(np.array([[4.0 * i, 2.0, 4.0 * j] for i in range(6) for j in range(6)]), kq=attenuation_for_range(8.0))
    bins = LightBins(edges)
    grid_x = bins.origin[0] + bins.x0 + bins.cell * np.arange(bins.nx + 1)
    grid_z = bins.origin[2] + bins.z0 + bins.cell * np.arange(bins.nz + 1)
    on_edges = np.array([[x, 0.0, z] for x in grid_x[::2] for z in grid_z[::2]], np.float32)
    check_against_reference(on_edges, edges)


def test_a_light_at_the_agent_centre_or_feet_and_zero_lights_are_defined():
    lights = PointLights()
    lights.add([[5.0, 0.9, 5.0], [9.0, 0.0, 9.0]], kq=attenuation_for_range(6.0))
    position = np.array([[5.0, 0.0, 5.0], [9.0, 0.0, 9.0]], np.float32)
    (lamps, direction, colour), _ = the_gather(position, lights)
    # agent 0 has the first light at its centre (att(0) = 1 / Kc = 1), agent 1 the second at its feet
    assert lamps[0] == pytest.approx(np.full(3, 1.0 + _att(lights, 1, math.hypot(4.0 * math.sqrt(2), 0.9))), rel=1e-4)
    assert lamps[1] == pytest.approx(np.full(3, _att(lights, 1, 0.9) + _att(lights, 0, 4.0 * math.sqrt(2))), rel=1e-4)
    assert np.isfinite(direction).all() and np.allclose(np.linalg.norm(direction, axis=1), 1.0)
    check_against_reference(position, lights)
    (lamps, direction, colour), _ = the_gather(position, PointLights())
    assert np.all(lamps == 0) and np.all(colour == 0) and np.allclose(direction, [0, 1, 0])
    (lamps, _, _), _ = the_gather(np.zeros((0, 3), np.float32), lights)
    assert lamps.shape == (0, 3)


def _att(lights, k, d):
    return 1.0 / (lights.kc[k] + lights.kl[k] * d + lights.kq[k] * d * d)


def test_lights_that_never_fade_reach_everyone_and_far_from_the_origin_is_exact():
    lights = PointLights()
    lights.add([[0.0, 50.0, 0.0]], kc=10.0, kl=0.0, kq=0.0)  # infinite range: att 0.1 everywhere
    far = 1.0e6 + 0.37
    lights.add([[far, 3.0, far]], kq=attenuation_for_range(12.0))
    position = np.array([[far, 0.0, far + 2.0], [-500.0, 0.0, 300.0]], np.float32)
    (lamps, _, _), ref = the_gather(position, lights)
    assert lamps[1] == pytest.approx(np.full(3, 0.1 * 1.0), rel=1e-5)  # diffuse 1, ambient 0
    position64 = position.astype(np.float64)
    d = np.linalg.norm(position64[0] + [0, 0.9, 0] - lights.position[1])
    assert lamps[0] == pytest.approx(np.full(3, 0.1 + _att(lights, 1, d)), rel=1e-3)


# -- the sun --------------------------------------------------------------------------------------------------
def test_the_sun_fades_out_at_the_horizon_and_gives_nothing_below_it():
    high = Sunlight(direction=[0.3, 0.9, 0.1])
    horizon = Sunlight(direction=[1.0, 0.0, 0.0])
    below = Sunlight(direction=[1.0, -0.2, 0.0])
    assert np.allclose(high.direct, high.colour)
    assert np.allclose(horizon.direct, 0.5 * horizon.colour)
    assert np.all(below.direct == 0)
    wall = below.shade(np.ones(3), np.array([1.0, 0.0, 0.0]))  # a wall facing the set sun: ambient only
    assert np.allclose(wall, below.ambient)
    with pytest.raises(InvalidValueError):
        Sunlight(direction=[0.0, 0.0, 0.0])
    with pytest.raises(InvalidValueError):
        Sunlight(colour=[1.0, np.nan, 0.0])


# -- frames --------------------------------------------------------------------------------------------------
W, H = 200, 150


@pytest.fixture(scope="module")
def template():
    model = make_walker(WalkerSpec(detail=12, keyframes=2))
    return model, bake(model, LatLongLayout(32, 8), BakeParams(image_size=128, distance=12.0), progress=False)


def night_world(template, lights, city=None, activation=12.0, size=(W, H), **settings):
    model, db = template
    world = World(seed=0, capacity=8)
    world.insert(city or City([], [], [-60, -60, 60, 60]))
    world.insert(Sunlight(direction=NIGHT_SUN.direction, colour=NIGHT_SUN.colour, ambient=NIGHT_SUN.ambient))
    world.add_plugin(RenderPlugin(width=size[0], height=size[1], model=model, db=db, palettes=4,
                                  settings=RenderSettings(activation=activation), progress=False))
    world.add_plugin(LightingPlugin(lights=lights, ambient_map=False, settings=LightingSettings(**settings)))
    return world


def test_a_lamp_over_an_empty_street_lights_a_pool_and_the_agent_under_it():
    lights = PointLights()
    lights.add([[0.0, 4.0, 0.0]], colour=(1.0, 0.9, 0.7), diffuse=8.0, kq=attenuation_for_range(16.0))
    world = night_world(template_small(), lights)
    world.spawn(2, position=[[0.5, 0.0, 0.0], [30.0, 0.0, 0.0]], heading=[0.0, 0.0], palette=[0, 0])
    camera = main_view(world).camera
    camera.eye, camera.target = np.array([0.0, 40.0, 0.01]), np.zeros(3)  # straight down
    world.step(0.0)
    image = world.resource(Views).main.target.read().astype(np.float64)
    lamp = world.agents["lamp_light"]
    assert lamp[0].sum() > 20 * lamp[1].sum() and lamp[1].sum() < 1e-6  # 30 m away is out of its 16 m range
    # ground pixels: within 6 m of the foot of the lamp against 20 m away (both away from the agents)
    ys, xs = np.mgrid[0:H, 0:W]
    metres_per_pixel = 2 * 40.0 * math.tan(Camera().fovy / 2) / H
    gx, gz = (xs - W / 2) * metres_per_pixel, (ys - H / 2) * metres_per_pixel
    r = np.hypot(gx, gz)
    inside = image[(r > 1.5) & (r < 6.0)].mean()
    outside = image[(r > 18.0) & (np.abs(gz) > 3)].mean()
    print(f"ground under the lamp {inside:.1f}, 18+ m away {outside:.1f} (of 255)")
    assert inside > 3 * max(outside, 1.0) and inside - outside > 15  # the pool against the night's sky ambient
    world.close()


_TEMPLATE = {}


def template_small():
    if "t" not in _TEMPLATE:
        model = make_walker(WalkerSpec(detail=10, keyframes=2))
        _TEMPLATE["t"] = model, bake(model, LatLongLayout(16, 4), BakeParams(image_size=64, distance=12.0),
                                     progress=False)
    return _TEMPLATE["t"]


def test_polygons_and_impostors_agree_under_a_point_light_at_the_activation_distance(template):
    """Mean colour over the agent's pixels, polygon against impostor, lit by one lamp (no sun), per pixel.

    Both read the same per-agent light; the impostor's normals are the baked ones. Viewed off-sample (a
    quarter step from the nearest sample) at the bake distance, 1:1 scale, blended mode; within 3%.
    """
    model, db = template
    size = 128
    height = int(round(size * math.tan(Camera().fovy / 2) / math.tan(math.asin(db.radius / db.params["distance"]))))
    centre = np.array([0.0, db.centre[1], 0.0])
    errors = []
    for azimuth, elevation in ((30.0, 12.0), (140.0, 28.0), (250.0, 8.0)):
        a, e = math.radians(azimuth), math.radians(elevation)
        eye = centre + db.params["distance"] * np.array([math.cos(e) * math.sin(a), math.sin(e),
                                                          math.cos(e) * math.cos(a)])
        lights = PointLights()
        lights.add([[2.0 * math.sin(a + 0.8), 3.0, 2.0 * math.cos(a + 0.8)]], diffuse=3.0,
                   kq=attenuation_for_range(12.0))
        images = {}
        for label, activation, n in (("polygon", 1e9, 1), ("impostor", 0.0, 1), ("empty", 0.0, 0)):
            world = night_world(template, lights, activation=activation, size=(height, height))
            world.resource(RenderSettings).blend = True
            world.spawn(n, position=np.zeros((n, 3)), palette=np.ones(n, np.int32))
            camera = main_view(world).camera
            camera.eye, camera.target = eye, centre
            world.step(0.0)
            images[label] = world.resource(Views).main.target.read().astype(np.float64)
            world.close()
        empty = images.pop("empty")
        masks = {k: np.abs(v - empty).sum(axis=2) > 6 for k, v in images.items()}  # the agent's pixels
        both = masks["polygon"] & masks["impostor"]
        assert both.sum() > 0.8 * masks["polygon"].sum()
        base, mean = images["polygon"][both].mean(axis=0), images["impostor"][both].mean(axis=0)
        errors.append(float(np.abs(mean - base).max() / base.mean()))
    print("mean colour error under a point light:", ", ".join(f"{e:.2%}" for e in errors))
    assert max(errors) <= 0.03


def test_flat_and_per_pixel_lighting_differ_and_the_switches_work(template):
    lights = PointLights()
    lights.add([[3.0, 1.5, 0.0]], diffuse=4.0, kq=attenuation_for_range(12.0))
    images = {}
    for label, settings in (("per_pixel", {}), ("flat", {"per_pixel": False}), ("off", {"lamps": False}),
                            ("specular", {"specular": True})):
        world = night_world(template, lights, activation=0.0, **settings)
        world.spawn(1, position=[[0.0, 0.0, 0.0]], palette=0)
        camera = main_view(world).camera
        camera.eye, camera.target = np.array([0.0, 1.0, 8.0]), np.array([0.0, 0.9, 0.0])
        world.step(0.0)
        images[label] = world.resource(Views).main.target.read().astype(np.float64)
        world.close()
    agent = np.abs(images["per_pixel"] - images["off"]).sum(axis=2) > 6
    assert agent.sum() > 50
    assert images["flat"][agent].mean() > images["per_pixel"][agent].mean()  # N.L <= 1 everywhere
    assert images["off"][agent].mean() < images["per_pixel"][agent].mean()
    assert images["specular"][agent].mean() > images["per_pixel"][agent].mean()


def test_the_night_lamps_stand_on_the_street_near_the_building_fronts():
    from engine.city.procedural import make_city

    city = make_city(seed=0, size=240.0)
    world = World(seed=0, capacity=1)
    world.add_plugin(NavigationPlugin(city=city))
    hm, walkable = world.resource(Heightmap), world.resource(Walkable).mask
    lamps = street_lamps(hm, walkable, np.random.default_rng(0), 5000, 9.0)
    assert len(lamps) > 100
    i, j = hm.cell_of(lamps[:, 0], lamps[:, 2])
    assert walkable[i, j].all() and np.all(hm.heights[i, j] < 0.05)
    gaps = np.linalg.norm(lamps[:, None, [0, 2]] - lamps[None, :, [0, 2]], axis=2) + np.eye(len(lamps)) * 1e9
    assert gaps.min() >= 9.0
    assert street_lamps(hm, walkable, np.random.default_rng(0), 0).shape == (0, 3)  # --lamps 0: none
    world.close()


def test_a_lighting_world_steps_headless_and_writes_only_the_declared_columns():
    from engine.city.procedural import make_city

    world = World(seed=0, capacity=64)
    nav = NavigationPlugin(city=make_city(seed=1, size=120.0))
    world.add_plugin(nav)
    lights = PointLights()
    world.add_plugin(LightingPlugin(lights=lights))
    ids = nav.spawn(world, 50)[:5]
    lights.add(world.agents["position"][world.agents.rows_of(ids)] + [0.0, 3.0, 0.0], kq=attenuation_for_range(10.0))
    world.finalize()
    for _ in range(3):
        world.step(1 / 30)
    lamp = world.agents["lamp_light"]
    assert np.isfinite(lamp).all() and lamp[world.agents.rows_of(ids)].min() > 0.05
    assert (world.agents["ambient"] <= 1).all() and (world.agents["ambient"] > 0).all()
    world.close()


def test_an_ambient_map_of_the_wrong_shape_is_refused():
    with pytest.raises(InvalidValueError, match="same"):
        AmbientMap(np.ones((3, 4)), np.zeros((4, 3)), 0, 0, 1.0)
    with pytest.raises(InvalidValueError, match="in \\[0, 1\\]"):
        AmbientMap(np.full((2, 2), 1.5), np.zeros((2, 2)), 0, 0, 1.0)


def test_the_night_demo_runs_headless_dark_with_lamps_and_says_so_in_its_metrics(tmp_path, monkeypatch):
    import json

    from PIL import Image

    from game.city_demo import main

    monkeypatch.setenv("THRONG_CACHE_DIR", str(tmp_path / "cache"))
    out = tmp_path / "night"
    assert main(["--headless", "--scene", "night", "--frames", "2", "--agents", "400", "--width", "240",
                 "--height", "180", "--keyframes", "2", "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["lights"] >= 1000 and metrics["lighting_ms"] > 0
    assert {"LightGather", "BinLights", "AmbientLookup", "CarriedLights"} <= set(metrics["per_frame"][0]["systems_ms"])
    image = np.asarray(Image.open(out / "frame_0001.png")).astype(float).mean(axis=2)
    assert (image < 40).mean() > 0.6 and (image > 100).mean() > 0.002  # mostly dark, with bright lamp pools


def test_the_lanterns_follow_their_carriers():
    from engine.city.procedural import make_city
    from game.night import LANTERN_HEIGHT, light_the_night

    world = World(seed=2, capacity=64)
    nav = NavigationPlugin(city=make_city(seed=2, size=120.0))
    world.add_plugin(nav)
    lights = PointLights()
    world.add_plugin(LightingPlugin(lights=lights, ambient_map=False))
    nav.spawn(world, 40)
    light_the_night(world, lights, lamps=20, lanterns=5)
    world.finalize()
    carried = next(s for s in world.active_systems if type(s).__name__ == "CarriedLights")
    for _ in range(10):
        world.step(1 / 30)
    rows = world.agents.rows_of(carried.carriers)
    assert np.allclose(lights.position[carried.lights], world.agents["position"][rows] + [0, LANTERN_HEIGHT, 0],
                       atol=1e-4)
    world.close()


def test_ten_thousand_lights_on_one_spot_render_a_finite_frame():
    """The city's tile there lists 10,000 lights; it evaluates the first 256 (MAX_TILE_LIGHTS), the crowd all."""
    lights = PointLights()
    lights.add(np.tile([0.0, 3.0, 0.0], (10_000, 1)), diffuse=0.05, kq=attenuation_for_range(8.0))
    world = night_world(template_small(), lights, activation=0.0)
    world.spawn(1, position=[[1.0, 0.0, 0.0]], palette=[0])
    camera = main_view(world).camera
    camera.eye, camera.target = np.array([0.0, 20.0, 12.0]), np.zeros(3)
    world.step(0.0)
    image = world.resource(Views).main.target.read().astype(np.float64)
    assert world.agents["lamp_light"][0].min() > 1.0 and np.isfinite(world.agents["lamp_light"]).all()
    assert image[H // 2 - 10: H // 2 + 10, W // 2 - 10: W // 2 + 10].mean() > image[:10].mean() + 20
    world.close()


def test_the_packed_light_code_round_trips_within_its_stated_error():
    from engine.render.light_code import MAX_RGB9E5, decode, encode_octahedral, encode_rgb9e5

    rng = np.random.default_rng(4)
    colours = np.concatenate([rng.uniform(0, 3, (500, 3)), rng.exponential(0.01, (200, 3)),
                              [[0, 0, 0], [1e-9, 0, 0], [70000.0, 1.0, 0.0], [5.0, 5.0, 5.0], [0.5, 0.25, 0.125]]])
    directions = rng.normal(size=(705, 3))
    directions[:6] = [[0, 1, 0], [0, -1, 0], [1, 0, 0], [0, 0, -1], [1e-9, -1, 1e-9], [0.6, -0.8, 0]]
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    code = np.array([[encode_rgb9e5(*c), encode_rgb9e5(*c[::-1]), encode_octahedral(*d)]
                     for c, d in zip(colours, directions)], np.int32)
    lamps, key, direction = decode(code)
    clamped = np.minimum(colours, MAX_RGB9E5)
    assert np.all(np.abs(lamps - clamped) <= clamped.max(axis=1, keepdims=True) * 2.0 ** -9 + 2.0 ** -24)
    assert np.allclose(key, lamps[:, ::-1])
    angle = np.degrees(np.arccos(np.clip((direction * directions).sum(axis=1), -1, 1)))
    assert angle.max() < 0.01
    assert encode_rgb9e5(np.nan, -1.0, 0.0) == 0 and encode_octahedral(0.0, 0.0, 0.0) == encode_octahedral(0, 1, 0)


def test_moving_lights_rewrite_the_city_light_textures_in_place():
    from engine.render.lighting_gpu import LightingGPU

    lights = PointLights()
    lights.add([[0.0, 4.0, 0.0]], diffuse=8.0, kq=attenuation_for_range(16.0))
    world = night_world(template_small(), lights)
    camera = main_view(world).camera
    camera.eye, camera.target = np.array([0.0, 40.0, 0.01]), np.zeros(3)
    world.step(0.0)
    first = world.resource(Views).main.target.read().astype(np.float64)
    textures = [id(t) for t in world.resource(LightingGPU).grid]
    lights.move([0], [[0.0, 4.0, 0.5]])  # a small move: the same grid size, so the same textures, new contents
    world.step(0.0)
    moved = world.resource(Views).main.target.read().astype(np.float64)
    assert [id(t) for t in world.resource(LightingGPU).grid] == textures
    assert np.abs(moved - first).max() > 0  # the pool moved with the lamp
    world.close()
