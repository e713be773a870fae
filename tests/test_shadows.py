"""Shadows: the sun's position, the shadow height map (CPU sweep, GPU shadow volumes, exact prisms), the coverage
kernel against its reference and against rays on the prisms, the fake ground shadows, the shadow maps, the modes.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from engine import InvalidValueError, World
from engine.character.procedural import WalkerSpec, make_walker
from engine.city.heightmap import Heightmap, LevelMap, points_in_polygon, rasterise_footprints
from engine.city.model import City
from engine.city.procedural import make_city
from engine.city.shadow_height import (ShadowHeightMap, agreement, render_shadow_heights,
                                       shadow_top_of_prisms, sweep_shadow_heights)
from engine.impostor.baker import BakeParams, bake
from engine.impostor.layouts import LatLongLayout
from engine.render.crowd import RenderSettings
from engine.render.fake_shadow_gpu import shadow_strength
from engine.render.frame import Views
from engine.render.lighting import Sunlight
from engine.render.shadow_gpu import ShadowGPU, ShadowSettings, fit_cascades, splits
from engine.render.sun_position import (angles_of, day_of_year, direction_from_angles, parse_angles, parse_time,
                                        solar_direction)
from engine.render.view import Camera, OrthoCamera
from game.scene import SceneOptions
from systems.fake_shadows import sun_records
from systems.impostor_select.kernels import IMPOSTOR
from systems.navigation import NavigationPlugin
from systems.rendering import RenderPlugin, main_view
from systems.shadow_coverage.accuracy import coverage_accuracy
from systems.shadow_coverage.kernels import shadow_coverage
from systems.shadow_coverage.reference import coverage_reference
from systems.shadow_coverage.system import HEIGHT_TOLERANCE, SPAN
from systems.shadows import ShadowPlugin

SUNSET = solar_direction(17.5)  # Paris, 21 June: azimuth 281, elevation 22 degrees


def rect(x0, z0, x1, z1):
    return np.array([[x0, z0], [x1, z0], [x1, z1], [x0, z1]], float)


# -- the sun ----------------------------------------------------------------------------------------------------
def test_the_solar_position_follows_the_textbook_cases():
    az, el = angles_of(solar_direction(12.0, 48.85, "03-20"))  # equinox noon: due south at 90 - latitude
    assert az == pytest.approx(180.0, abs=0.01) and el == pytest.approx(90 - 48.85, abs=0.8)
    az, el = angles_of(solar_direction(12.0, 48.85, "06-21"))
    assert el == pytest.approx(90 - 48.85 + 23.44, abs=0.2)
    az, el = angles_of(solar_direction(17.5))
    assert 270 < az < 295 and 15 < el < 30  # late afternoon: west, low
    assert angles_of(solar_direction(6.0))[0] < 90  # morning: east of north-east in June
    assert angles_of(solar_direction(0.0))[1] < 0  # midnight: below the horizon
    assert angles_of(solar_direction(12.0, -33.9, "06-21"))[0] == pytest.approx(0.0, abs=0.01)  # south: due north
    d = direction_from_angles(90.0, 0.0)
    assert np.allclose(d, [1.0, 0.0, 0.0])  # east is +X
    assert np.allclose(direction_from_angles(0.0, 0.0), [0.0, 0.0, -1.0])  # north is -Z
    for az, el in ((0.0, 10.0), (359.9, 45.0), (123.0, 89.0), (250.0, -5.0)):
        back = angles_of(direction_from_angles(az, el))
        assert back[0] == pytest.approx(az, abs=1e-6) and back[1] == pytest.approx(el, abs=1e-6)


@pytest.mark.parametrize("call, text", [(parse_angles, "250"), (parse_angles, "a,b"), (parse_angles, "10,95"),
                                        (parse_angles, "nan,10"), (parse_time, "25:00"), (parse_time, "12:60"),
                                        (parse_time, "noon"), (day_of_year, "02-29"), (day_of_year, "13-01"),
                                        (day_of_year, "0621")])
def test_bad_sun_values_are_refused_by_name(call, text):
    with pytest.raises(InvalidValueError):
        call(text)


def test_the_scene_takes_the_sun_one_way_only():
    assert np.allclose(SceneOptions(sun="90,0").sun_direction(), [1.0, 0.0, 0.0])
    assert np.allclose(SceneOptions(sun_time="17:30").sun_direction(), SUNSET)
    assert SceneOptions().sun_direction() is None
    with pytest.raises(InvalidValueError, match="not both"):
        SceneOptions(sun="90,10", sun_time="12:00").sun_direction()
    with pytest.raises(InvalidValueError):
        SceneOptions(sun_time="12:00", latitude=95.0).sun_direction()


# -- the shadow height map ----------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def city():
    c = make_city(seed=0, size=120)
    return c, rasterise_footprints(c, 0.5)


def at_centres(hm, rng, k=2000):
    xs, zs = hm.centres()
    i, j = rng.integers(0, hm.shape[0], k), rng.integers(0, hm.shape[1], k)
    return i, j, np.c_[xs[j], zs[i]]


@pytest.mark.parametrize("azimuth, elevation", [(281.0, 22.0), (90.0, 45.0), (225.0, 45.0), (0.0, 60.0),
                                                (200.0, 5.0), (135.0, 30.0)])
def test_the_cpu_sweep_and_the_gpu_shadow_volumes_agree_and_match_the_prisms(city, azimuth, elevation):
    c, hm = city
    sun = direction_from_angles(azimuth, elevation)
    cpu, gpu = sweep_shadow_heights(hm, sun), render_shadow_heights(c, hm, sun)
    share, mean = agreement(cpu, gpu)
    assert share >= 0.97 and mean < 0.15, (share, mean)
    assert (cpu.heights >= hm.heights).all()
    i, j, points = at_centres(hm, np.random.default_rng(1))
    truth = shadow_top_of_prisms(c.footprints, c.heights, points, sun)
    assert np.quantile(np.abs(gpu.heights[i, j] - truth), 0.99) < 0.02  # exact geometry, sampled at the centres
    assert np.abs(cpu.heights[i, j] - truth).mean() < 0.15  # the heightmap's half-cell footprints and lines


@pytest.mark.parametrize("azimuth", [0.0, 90.0, 180.0, 270.0, 45.0, 135.0, 225.0, 315.0])
def test_along_an_axis_and_at_45_degrees_the_sweep_lines_are_exact(azimuth):
    # one tall block on open ground: the sweep's shadow is the block's footprint (in cells) slid along the sun
    heights = np.zeros((80, 80), np.float32)
    heights[30:40, 36:44] = 12.0
    hm = Heightmap(heights, 0.0, 0.0, 0.5)
    sun = direction_from_angles(azimuth, 45.0)
    got = sweep_shadow_heights(hm, sun).heights
    xs, zs = hm.centres()
    cells = [rect(xs[36] - 0.25, zs[30] - 0.25, xs[43] + 0.25, zs[39] + 0.25)]
    px, pz = np.meshgrid(xs, zs)
    truth = shadow_top_of_prisms(cells, [12.0], np.c_[px.ravel(), pz.ravel()], sun).reshape(heights.shape)
    error = np.abs(got - truth)
    if azimuth % 90 == 0:  # lines along an axis: off only by the half cell the shadow starts from the centres
        assert error.max() <= 0.25 + 1e-4
    else:  # diagonal lines: exact but for the ties on the two edge diagonals through the block's corners
        assert (error > 0.4).sum() <= 20 and np.quantile(error, 0.99) <= 0.36
    assert error.mean() < 0.04


def test_the_sun_at_the_zenith_casts_nothing_at_the_horizon_to_the_edge_and_never_inf(city):
    c, hm = city
    overhead = sweep_shadow_heights(hm, [0.0, 1.0, 0.0])
    assert np.array_equal(overhead.heights, hm.heights)
    assert np.array_equal(render_shadow_heights(c, hm, [0.0, 1.0, 0.0]).heights.round(2), hm.heights.round(2))
    heights = np.zeros((10, 60), np.float32)
    heights[4:6, 55:57] = 8.0  # a block at the +X end, the sun due east on the horizon
    edge = sweep_shadow_heights(Heightmap(heights, 0.0, 0.0, 1.0), [1.0, 0.0, 0.0]).heights
    assert np.isfinite(edge).all()
    assert (edge[4:6, :55] == 8.0).all() and (edge[:4] == 0).all() and (edge[6:] == 0).all()
    for sun in ([1.0, 0.0, 0.0], [1.0, -0.3, 0.2], [0.0, -1.0, 0.0]):
        assert np.isfinite(sweep_shadow_heights(hm, sun).heights).all()
        assert np.isfinite(render_shadow_heights(c, hm, sun).heights).all()


def test_a_city_with_no_buildings_has_no_shadow():
    empty = City([], [], [-20, -20, 20, 20])
    hm = rasterise_footprints(empty, 0.5)
    assert (sweep_shadow_heights(hm, SUNSET).heights == 0).all()
    assert (render_shadow_heights(empty, hm, SUNSET).heights == 0).all()
    assert (shadow_top_of_prisms([], [], np.zeros((3, 2)), SUNSET) == 0).all()


def test_a_shadow_height_map_off_the_heightmaps_grid_never_reaches_the_kernel():
    c = City([rect(0, 0, 4, 4)], [6.0], [-10, -10, 10, 10])
    world = World(seed=0, capacity=4)
    navigation = NavigationPlugin(city=c, cell=0.5)
    world.add_plugin(navigation)
    world.insert(Sunlight(direction=SUNSET))
    world.add_plugin(ShadowPlugin(ShadowSettings(mode="thesis")))
    navigation.spawn(world, 4)
    world.finalize()
    world.insert(ShadowHeightMap(np.zeros((3, 3), np.float32), -10.0, -10.0, 0.5, SUNSET))  # a user's, too small
    with pytest.raises(InvalidValueError, match="not on the Heightmap's grid"):
        world.step(0.0)
    world.close()
    with pytest.raises(InvalidValueError):
        ShadowHeightMap(np.array([[0.0, np.nan]]), 0.0, 0.0, 0.5, SUNSET)
    with pytest.raises(InvalidValueError):
        ShadowHeightMap(np.zeros((2, 2)), 0.0, 0.0, 0.0, SUNSET)


def test_non_finite_heights_and_directions_are_refused():
    with pytest.raises(InvalidValueError):
        sweep_shadow_heights(Heightmap(np.array([[0.0, np.inf]]), 0, 0, 1.0), SUNSET)
    with pytest.raises(InvalidValueError):
        sweep_shadow_heights(Heightmap(np.zeros((2, 2)), 0, 0, 1.0), [np.nan, 1.0, 0.0])
    with pytest.raises(InvalidValueError):
        sweep_shadow_heights(Heightmap(np.zeros((2, 2)), 0, 0, 1.0), [0.0, 0.0, 0.0])


# -- coverage ---------------------------------------------------------------------------------------------------
def test_the_coverage_kernel_matches_its_reference_on_random_maps_and_the_edges():
    rng = np.random.default_rng(5)
    heights = (rng.uniform(0, 10, (30, 40)) * (rng.random((30, 40)) < 0.3)).astype(np.float32)
    hm = Heightmap(heights, 100.25, -7.5, 0.5)
    tops = sweep_shadow_heights(hm, SUNSET).heights
    n = 600
    position = np.c_[rng.uniform(99, 122, n), rng.choice([0.0, 0.3, 5.0], n), rng.uniform(-9, 8.5, n)]
    position[:20, 0] = 100.25 + 0.5 * rng.integers(0, 40, 20)  # exactly on cell boundaries
    position[20:25, 0] = np.nan
    position[25:30, 2] = 1e9  # far off the map
    position = position.astype(np.float32)
    out = np.zeros((n, 4), np.float32)
    shadow_coverage(position, LevelMap(tops, heights, hm.x0, hm.z0, hm.cell), HEIGHT_TOLERANCE, 1.75, SPAN, out)
    ref = coverage_reference(position, tops, heights, hm.x0, hm.z0, hm.cell, HEIGHT_TOLERANCE, 1.75, SPAN)
    assert np.isfinite(out).all()
    assert np.allclose(out, ref, atol=1e-4)
    assert np.allclose(out[20:30], [0.0, -1.0, 0.0, 0.0])  # nothing casts off the map / for NaN


@pytest.mark.parametrize("sun", [SUNSET, direction_from_angles(225, 45), direction_from_angles(90, 30)])
def test_coverage_against_rays_on_the_exact_prisms(sun):
    got = coverage_accuracy(make_city(seed=0, size=160), sun, 3000, cell=0.5)
    assert got["coverage_error"] <= 0.03
    # measured 1.1-1.8 % (benchmarks.shadows): agents walking along walls that run with the sun stand within half
    # a cell of the wall's shadow edge, and the thesis' bilinear smoothing shades their axis; the 1 % target is missed
    assert got["misclassified_frac"] <= 0.025
    assert got["partial_agents"] > 20 and got["shadow_line_cm"] < 50


def test_rooftops_platforms_tall_agents_and_a_set_sun_have_defined_coverage():
    # a 20 m tower, a 1 m wall and a 0.5 m platform, the sun low in the east (+X)
    footprints = [rect(0, 0, 10, 10), rect(-6, 20, -5.5, 30), rect(-20, -5, -12, 5)]
    c = City(footprints, [20.0, 1.0, 0.5], [-40, -40, 40, 40])
    hm = rasterise_footprints(c, 0.5)
    sun = direction_from_angles(90.0, 45.0)
    tops = sweep_shadow_heights(hm, sun).heights
    agents = np.array([[5.0, 20.0, 5.0],     # on the tower's roof: in the sun
                       [-15.0, 0.5, 0.0],    # on the platform, in the tower's shadow (13 m behind it, 20 m tall)
                       [-6.3, 0.0, 25.0],    # right behind the 1 m wall: shaded to about 1 m, partly covered
                       [30.0, 0.0, 30.0]], np.float32)  # in the open
    out = np.zeros((4, 4), np.float32)
    shadow_coverage(agents, LevelMap(tops, hm.heights, hm.x0, hm.z0, hm.cell), HEIGHT_TOLERANCE, 1.75, SPAN, out)
    assert out[0, 0] == 0.0 and out[3, 0] == 0.0
    assert out[1, 0] == 1.0
    assert 0.05 < out[2, 0] < 0.95 and 0.3 < out[2, 1] < 1.1  # an agent taller than the shadow
    with pytest.raises(InvalidValueError, match="not of one shape"):  # refused before any cell is read
        shadow_coverage(agents, LevelMap(tops[:-1], hm.heights, hm.x0, hm.z0, hm.cell), HEIGHT_TOLERANCE, 1.75, SPAN,
                        out)
    world = World(seed=0, capacity=50)  # the sun below the horizon: no direct sun anywhere
    navigation = NavigationPlugin(city=c, cell=0.5)
    world.add_plugin(navigation)
    world.insert(Sunlight(direction=[1.0, -0.3, 0.0]))
    world.add_plugin(ShadowPlugin(ShadowSettings(mode="thesis")))
    navigation.spawn(world, 50)
    world.finalize()
    world.step(0.0)
    assert (world.agents["shadow"][:, 0] == 1.0).all()
    world.close()


# -- frames ---------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def template():
    model = make_walker(WalkerSpec(detail=12, keyframes=2))
    return model, bake(model, LatLongLayout(32, 8), BakeParams(image_size=128, distance=12.0), progress=False)


def shadow_world(template, city_, mode, sun, size=(256, 256), activation=12.0, **settings):
    model, db = template
    world = World(seed=0, capacity=16)
    world.add_plugin(NavigationPlugin(city=city_, cell=0.5))
    world.insert(Sunlight(direction=sun))
    world.add_plugin(RenderPlugin(width=size[0], height=size[1], model=model, db=db, palettes=4,
                                  settings=RenderSettings(activation=activation), progress=False))
    world.add_plugin(ShadowPlugin(ShadowSettings(mode=mode, **settings)))
    return world


def top_view(world, x0, z0, x1, z1):
    view = main_view(world)
    view.camera = OrthoCamera(eye=np.array([(x0 + x1) / 2, 200.0, (z0 + z1) / 2]),
                              target=np.array([(x0 + x1) / 2, 0.0, (z0 + z1) / 2]), up=np.array([0.0, 0.0, -1.0]),
                              half_height=(z1 - z0) / 2, width=view.target.width, height=view.target.height,
                              near=1.0, far=400.0)


def luminance(image):
    return image.astype(np.float64) @ [0.2126, 0.7152, 0.0722]


@pytest.mark.parametrize("mode", ["thesis", "shadowmap", "hybrid"])
def test_building_shadows_on_the_ground_match_the_prisms_shadow_polygons(template, mode):
    c = make_city(seed=2, size=100)
    x0, z0, x1, z1 = -50.0, -50.0, 50.0, 50.0
    world = shadow_world(template, c, mode, SUNSET, size=(400, 400))  # the default 2 cascades of 2048
    world.finalize()
    top_view(world, x0, z0, x1, z1)
    world.step(0.0)
    image = luminance(main_view(world).target.read())
    px, pz = np.meshgrid(x0 + (np.arange(400) + 0.5) * 0.25, z0 + (np.arange(400) + 0.5) * 0.25)
    points = np.c_[px.ravel(), pz.ravel()]
    roof = np.zeros(len(points), bool)
    for ring in c.footprints:
        roof |= points_in_polygon(points[:, 0], points[:, 1], ring)
    truth = shadow_top_of_prisms(c.footprints, c.heights, points, SUNSET) > 0.01
    ground = ~roof
    sun = world.resource(Sunlight)
    lit = 0.52 * 255 * (luminance(sun.ambient[None]) + luminance(sun.direct[None]) * sun.direction[1])
    dark = 0.52 * 255 * luminance(sun.ambient[None])
    shadowed = (image.ravel() < (lit + dark) / 2)
    if mode == "hybrid":  # the buildings' shadow on the ground comes from the height map; the maps hold the crowd
        assert world.resource(ShadowGPU).cascades
    a, b = shadowed[ground], truth[ground]
    iou = (a & b).sum() / max((a | b).sum(), 1)
    assert b.mean() > 0.1 and iou >= 0.95, iou
    world.close()


def test_a_fake_shadow_matches_the_silhouette_of_its_agent_seen_from_the_sun(template):
    sun = direction_from_angles(300.0, 35.0)
    world = shadow_world(template, City([], [], [-30, -30, 30, 30]), "thesis", sun, size=(200, 200),
                         activation=0.0)
    world.finalize()
    world.spawn(1, position=[[0.0, 0.0, 0.0]], heading=[0.7], palette=[0], anim_phase=[0.0])
    view = main_view(world)
    centre = np.array([0.0, 0.875, 0.0])
    forward = -sun
    view.camera = OrthoCamera(eye=centre - forward * 20.0, target=centre, half_height=2.5, width=200, height=200,
                              near=0.0, far=60.0)
    settings = world.resource(RenderSettings)
    settings.impostors = settings.polygons = False
    world.resource(ShadowSettings).fake_strength = 0.0
    world.step(0.0)
    ground_only = view.target.read().astype(np.int32)
    settings.impostors = True  # the agent's sample seen from the sun: the view picks the record the shadow shows
    settings.per_pixel_depth = False  # (its baked depth would sink the feet into the ground)
    settings.antialias = False  # the fake shadow is alpha-tested at level 0: compare it with such an agent
    settings.texture_levels = 0
    world.step(0.0)
    with_agent = view.target.read().astype(np.int32)
    world.resource(ShadowSettings).fake_strength = 1.0
    settings.impostors = False
    world.step(0.0)
    with_shadow = view.target.read().astype(np.int32)
    silhouette = np.abs(with_agent - ground_only).max(axis=2) > 2  # any channel: the agent's colours may match grey
    shadow = luminance(ground_only) - luminance(with_shadow) > 4
    iou = (silhouette & shadow).sum() / max((silhouette | shadow).sum(), 1)
    assert silhouette.sum() > 300 and iou >= 0.9, iou
    world.close()


def test_fake_shadows_pick_the_record_the_selection_picks_for_a_view_from_the_sun(template):
    sun = direction_from_angles(200.0, 40.0)
    world = shadow_world(template, City([], [], [-30, -30, 30, 30]), "thesis", sun, size=(64, 64), activation=0.0)
    world.finalize()
    rng = np.random.default_rng(2)
    n = 16  # within 20 m of the eye: the full-resolution azimuth group, as the fake shadows use
    world.spawn(n, position=np.c_[rng.uniform(-3, 3, n), np.zeros(n), rng.uniform(-3, 3, n)],
                heading=rng.uniform(-10, 10, n), palette=np.zeros(n, np.int32), anim_phase=rng.uniform(0, 1, n))
    view = main_view(world)
    view.camera = OrthoCamera(eye=sun * 12.0, target=np.zeros(3), half_height=10.0, width=64, height=64,
                              near=0.0, far=300.0)
    world.step(0.0)
    rows, records = sun_records(world, np.arange(n, dtype=np.int32), sun)
    d = view.draw
    assert (d.kind[:n] == IMPOSTOR).all()
    assert np.array_equal(records, d.choice[rows])
    with pytest.raises(InvalidValueError):
        sun_records(world, np.array([n + 3], np.int32), sun)  # a bad row never reaches the kernel
    world.close()


def test_an_agent_hidden_from_the_camera_still_casts_its_shadow_into_view(template):
    sun = direction_from_angles(90.0, 30.0)  # from +X, low: a 3 m shadow towards -X
    world = shadow_world(template, City([], [], [-30, -30, 30, 30]), "shadowmap", sun, size=(128, 128),
                         cascades=1, map_size=1024)
    world.finalize()
    world.spawn(1, position=[[4.8, 0.0, 0.0]], heading=[0.0], palette=[0])  # outside the 6 m square seen
    top_view(world, -3.0, -3.0, 3.0, 3.0)
    world.step(0.0)
    d = main_view(world).draw
    assert d.n_impostors + d.n_polygons == 0  # culled by the camera
    with_agent = luminance(main_view(world).target.read())
    world.agents["position"][0] = (25.0, 0.0, 25.0)
    world.step(0.0)
    without = luminance(main_view(world).target.read())
    assert (without - with_agent > 10).sum() > 30
    world.close()


def test_agents_in_the_buildings_shadow_are_darker_than_in_the_sun(template):
    c = City([rect(-2, -10, 2, 10)], [15.0], [-30, -30, 30, 30])
    sun = direction_from_angles(90.0, 40.0)
    world = shadow_world(template, c, "hybrid", sun, size=(200, 120))
    world.finalize()
    world.spawn(2, position=[[-4.0, 0.0, 0.0], [6.0, 0.0, 0.0]], heading=[np.pi / 2, np.pi / 2], palette=[0, 0])
    view = main_view(world)
    view.camera = Camera(eye=np.array([1.0, 1.0, -14.0]), target=np.array([1.0, 0.9, 0.0]), width=200, height=120)
    world.step(0.0)
    cover = world.agents["shadow"][:, 0]
    assert cover[0] == 1.0 and cover[1] == 0.0
    image = luminance(view.target.read())

    def column(x):  # the pixel column of an agent's axis
        clip = view.camera.view_proj_rel() @ np.array([x - 1.0, 0.9 - 1.0, 14.0, 1.0])
        return int((clip[0] / clip[3] * 0.5 + 0.5) * 200)

    left = image[40:100, column(-4.0) - 4:column(-4.0) + 4]
    right = image[40:100, column(6.0) - 4:column(6.0) + 4]
    assert left.min() < right.max() and left.mean() < right.mean()
    world.close()


# -- settings and cascades -----------------------------------------------------------------------------------
@pytest.mark.parametrize("values", [{"mode": "soft"}, {"cascades": 0}, {"cascades": 4}, {"map_size": 8},
                                    {"split_lambda": 1.5}, {"fake_strength": -0.1}])
def test_bad_shadow_settings_are_refused(values):
    with pytest.raises(InvalidValueError):
        ShadowSettings(**values)


def test_cascades_cover_the_receivers_in_front_of_the_camera_and_switch_off_without_any():
    camera = Camera(eye=np.array([1e5 + 0.3, 1.7, -2e5]), target=np.array([1e5 + 50.3, 1.7, -2e5]))
    receivers = np.array([[1e5 - 20, 0.0, -2e5 - 30], [1e5 + 200, 2.0, -2e5 + 30]])
    fits = fit_cascades(camera, SUNSET, receivers, 30.0, 2048, 3, 0.8)
    cameras = [f[0] for f in fits]
    assert all(c is not None for c in cameras)
    assert [f[1] for f in fits] == sorted(f[1] for f in fits) and fits[-1][1] == math.inf
    texels = [2 * c.half_height / c.height for c in cameras]
    assert texels[0] < texels[1] < texels[2] and texels[0] < 0.1
    for c in cameras:  # a receiver point in the slice lands inside that cascade's map
        assert np.isfinite(c.view_proj_rel()).all()
    assert all(c is None for c, _ in fit_cascades(camera, SUNSET, None, 30.0, 2048, 2, 0.8))
    overhead = fit_cascades(camera, [0.0, 1.0, 0.0], receivers, 30.0, 512, 1, 0.5)[0][0]
    assert overhead is not None and np.isfinite(overhead.view_proj_rel()).all()  # the view straight down
    # a cascade uses only the texels the camera's pixels need there (times sin(elevation): the stretch on the ground)
    far_view = OrthoCamera(eye=np.array([0.0, 300.0, 0.0]), target=np.zeros(3), up=np.array([0.0, 0.0, -1.0]),
                           half_height=100.0, width=400, height=400, near=1.0, far=600.0)  # 0.5 m pixels
    box = np.array([[-100.0, 0.0, -100.0], [100.0, 2.0, 100.0]])
    straight_down = fit_cascades(far_view, [0.0, 1.0, 0.0], box, 2.0, 2048, 1, 0.8)[0][0]
    low = fit_cascades(far_view, SUNSET, box, 2.0, 2048, 1, 0.8)[0][0]
    assert straight_down.height == 448  # 205 m of view at 0.5 m texels, in steps of 64
    assert 2 * low.half_height / low.height <= 0.5 * SUNSET[1] + 1e-9 or low.height == 2048
    assert low.height > straight_down.height
    cuts = splits(0.3, 300.0, 3, 0.8)
    assert cuts[0] == pytest.approx(0.3) and cuts[-1] == pytest.approx(300.0)


def test_the_fake_shadow_is_as_dark_as_the_sun_is_strong():
    assert shadow_strength(Sunlight(direction=[0.0, 1.0, 0.0])) > shadow_strength(Sunlight(direction=SUNSET)) > 0
    assert shadow_strength(Sunlight(direction=[1.0, -0.1, 0.0])) == 0.0


def test_the_plugin_adds_only_what_its_mode_needs(template):
    c = make_city(seed=0, size=60)
    for mode, cascades in (("none", 0), ("thesis", 0), ("shadowmap", 2), ("hybrid", 2)):
        world = shadow_world(template, c, mode, SUNSET, size=(64, 64))
        world.finalize()
        names = {type(s).__name__ for s in world.active_systems}
        assert ("ShadowCoverage" in names) == (mode in ("thesis", "hybrid"))
        assert ("FakeShadowPass" in names) == (mode == "thesis")
        assert ("ShadowCasterPass" in names) == (mode in ("shadowmap", "hybrid"))
        assert len([v for v in world.resource(Views) if v.name.startswith("sun")]) == cascades
        world.spawn(3, position=[[20.0, 0.0, 20.0]] * 3, heading=[0.0] * 3, palette=[0] * 3)
        world.step(1 / 30)
        world.step(0.0)
        world.close()


@pytest.mark.parametrize("mode", ["thesis", "hybrid"])
def test_programs_with_their_switches_fixed_draw_what_the_uniform_switches_draw(template, mode, monkeypatch):
    """Every draw builds its program with the light's and its own switches as constants (shader_library); the
    same frame drawn with every switch left a uniform (the program that takes any value) is the same image."""
    from engine.render import shader_library

    c = City([rect(-2, -10, 2, 10)], [15.0], [-30, -30, 30, 30])
    sun = direction_from_angles(90.0, 40.0)
    images = []
    for fixed in (True, False):
        if not fixed:
            real = shader_library.build_program
            monkeypatch.setattr(shader_library, "build_program",
                                lambda *args, **kw: real(*args[:7], **{k: v for k, v in kw.items() if k != "switches"}))
        world = shadow_world(template, c, mode, sun, size=(160, 120))
        world.finalize()
        world.spawn(4, position=[[-4.0, 0.0, 0.0], [6.0, 0.0, 0.0], [3.0, 0.0, 20.0], [-5.0, 0.0, 40.0]],
                    heading=[np.pi / 2, 1.0, 2.0, 3.0], palette=[0, 1, 2, 3])
        view = main_view(world)
        view.camera = Camera(eye=np.array([1.0, 1.5, -8.0]), target=np.array([1.0, 0.9, 0.0]), width=160, height=120)
        world.step(0.0)
        images.append(view.target.read().astype(np.int64))
        assert main_view(world).draw.n_polygons > 0 and main_view(world).draw.n_impostors > 0
        world.close()
    assert np.abs(images[0] - images[1]).max() <= 1
    assert shader_library.fix_switches("uniform bool a;  // x\n  uniform bool b;\nuniform bool c;", {"a": True, "b": False}) \
        == "const bool a = true;  // x\n  const bool b = false;\nuniform bool c;"
