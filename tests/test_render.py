"""Crowd rendering (headless GL, small framebuffers): palettes, occlusion, headings, selection, switch, hard cases."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from engine import World
from engine.city.model import City
from engine.character.procedural import WalkerSpec, make_walker
from engine.impostor.baker import BakeParams, bake
from engine.impostor.layouts import LatLongLayout
from engine.render.lighting import Sunlight
from engine.render.view import Camera
from engine.image_metrics import psnr, ssim
from engine.render.crowd import RenderSettings
from engine.render.frame import SKY
from engine.render.instances import InstanceLayout
from engine.render.scene_gpu import SceneGPU
from systems.rendering import RenderPlugin, main_view

W, H = 160, 120


@pytest.fixture(scope="module")
def template():
    model = make_walker(WalkerSpec(detail=12, keyframes=4))
    return model, bake(model, LatLongLayout(16, 4), BakeParams(image_size=64, distance=12.0), progress=False)


def scene(template, city=None, n=0, activation=5.0, palettes=4, eye=(0.0, 1.0, 9.0), target=(0.0, 1.0, 0.0),
          per_pixel_depth=True):
    model, db = template
    world = World(seed=0, capacity=max(n, 1))
    if city is not None:
        world.insert(city)
    plugin = RenderPlugin(width=W, height=H, model=model, db=db, palettes=palettes,
                          settings=RenderSettings(activation=activation, per_pixel_depth=per_pixel_depth))
    world.add_plugin(plugin)
    camera = main_view(world).camera
    camera.eye, camera.target = np.array(eye, float), np.array(target, float)
    return world, plugin


def frame(world):
    world.step(0.0)
    return main_view(world).target.read().astype(np.int64)


def crowd_pixels(image):
    sky = np.round(np.array(SKY) * 255).astype(np.int64)
    return np.abs(image - sky).sum(axis=2) > 6


def test_region_colour_comes_from_the_agents_palette(template):
    world, _ = scene(template)
    world.spawn(1, position=[[0.0, 0.0, 0.0]], heading=0.0)
    gpu = world.resource(SceneGPU).crowd
    for colour, channel in (((1.0, 0.0, 0.0), 0), ((0.0, 1.0, 0.0), 1)):
        table = np.zeros((4, 5, 3), np.float32)
        table[0, 2] = colour  # the shirt of palette 0
        rgba = np.concatenate([table, np.ones((4, 5, 1), np.float32)], axis=2)
        gpu.palettes.write((rgba * 255).astype(np.uint8).tobytes())
        image = frame(world)
        pixels = image[crowd_pixels(image)]
        assert len(pixels) > 50
        strong = pixels[:, channel] > 2 * (pixels.sum(axis=1) - pixels[:, channel]) + 10
        assert strong.sum() > 20, "shirt pixels take the palette's colour"
        other = 1 - channel
        assert not (pixels[:, other] > 2 * (pixels.sum(axis=1) - pixels[:, other]) + 10).any()
    world.close()


def test_agent_behind_a_building_is_hidden(template):
    wall = City([np.array([[-3.0, 8.0], [3.0, 8.0], [3.0, 9.0], [-3.0, 9.0]])], [6.0], [-30, -30, 30, 30])
    open_ground = City([], [], [-30, -30, 30, 30])
    counts = []
    for city in (open_ground, wall):
        world, _ = scene(template, city=city, eye=(0.0, 1.5, 12.0))
        world.spawn(1, position=[[0.0, 0.0, 0.0]], heading=0.0)
        image = frame(world)
        empty_world, _ = scene(template, city=city, eye=(0.0, 1.5, 12.0))
        background = frame(empty_world)
        counts.append(int((np.abs(image - background).sum(axis=2) > 6).sum()))
        world.close()
        empty_world.close()
    assert counts[0] > 50 and counts[1] == 0, counts


def projected_box(camera, points):
    clip = np.c_[points - camera.eye, np.ones(len(points))] @ camera.view_proj_rel().T
    ndc = clip[:, :2] / clip[:, 3:4]
    x = (ndc[:, 0] * 0.5 + 0.5) * W
    y = (1 - (ndc[:, 1] * 0.5 + 0.5)) * H
    return x.min(), x.max(), y.min(), y.max()


@pytest.mark.parametrize("heading", [0.0, 0.9, math.pi / 2, 4.0])
def test_quad_turns_with_the_heading(template, heading):
    world, _ = scene(template, eye=(6.0, 4.0, 16.0))
    world.spawn(1, position=[[0.0, 0.0, 0.0]], heading=heading)
    image = frame(world)
    draw = main_view(world).draw
    assert draw.n_impostors == 1
    record = int(draw.choice[draw.impostor_rows[0]])
    corners = template[1].corners[record].astype(np.float64)
    c, s = math.cos(heading), math.sin(heading)
    turned = np.c_[c * corners[:, 0] + s * corners[:, 2], corners[:, 1], -s * corners[:, 0] + c * corners[:, 2]]
    x0, x1, y0, y1 = projected_box(main_view(world).camera, turned)
    ys, xs = np.nonzero(crowd_pixels(image))
    assert abs(xs.min() - x0) <= 2 and abs(xs.max() + 1 - x1) <= 2
    assert abs(ys.min() - y0) <= 2 and abs(ys.max() + 1 - y1) <= 2
    world.close()


def test_nearest_mode_shows_the_sample_that_encode_picks(template):
    model, db = template
    world, _ = scene(template, eye=(5.0, 6.0, 14.0))
    heading = 0.7
    world.spawn(1, position=[[0.0, 0.0, 0.0]], heading=heading)
    image = frame(world)
    camera, draw = main_view(world).camera, main_view(world).draw
    v = camera.eye - np.array([0.0, db.centre[1], 0.0])
    c, s = math.cos(heading), math.sin(heading)
    local = np.array([v[0] * c - v[2] * s, v[1], v[0] * s + v[2] * c])
    expected = db.layout.encode(local[None])[0]
    assert int(draw.choice[draw.impostor_rows[0]]) == expected  # keyframe 0 at phase 0
    gpu, target = world.resource(SceneGPU).crowd, main_view(world).target
    layout = world.resource(InstanceLayout)
    lanes = layout.offsets()
    for record, same in ((expected, True), ((expected + 1) % db.layout.count, False)):
        instance = layout.empty(1)  # written here, by hand: independent of selection and gather
        instance[0, lanes["position"]: lanes["position"] + 3] = -camera.eye  # the feet at the origin
        instance[0, lanes["heading"]] = heading
        instance.view(np.int32)[0, lanes["sample"]] = record
        instance.view(np.int32)[0, lanes["palette"]] = int(world.agents["palette"][0])
        instance.view(np.int32)[0, lanes["lod"]] = int(draw.lod[0])  # the texture level the selection picked
        target.framebuffer.use()
        target.framebuffer.clear(*SKY, 1.0, depth=1.0)
        settings = world.resource(RenderSettings)
        gpu.draw_impostors(instance, camera, world.resource(Sunlight), True, levels=settings.texture_levels,
                           antialias=settings.antialias)
        direct = target.read().astype(np.int64)
        assert np.array_equal(direct, image) == same
    world.close()


def test_antialiased_impostors_approach_the_supersampled_image(template):
    """An agent 25 pixels tall: its antialiased frame is within a few dB of the same impostor drawn at 4 x 4
    samples per pixel and filtered, and far closer to it than the alpha-tested frame."""
    model, db = template
    images = {}
    for label, scale, antialias in (("truth", 4, False), ("hard", 1, False), ("soft", 1, True)):
        world = World(seed=0, capacity=1)
        world.add_plugin(RenderPlugin(width=W * scale, height=H * scale, model=model, db=db, palettes=1,
                                      settings=RenderSettings(activation=0.0, antialias=antialias)))
        camera = main_view(world).camera
        camera.eye, camera.target = np.array([4.5, 2.5, 11.0]), np.array([0.0, 0.9, 0.0])
        world.spawn(1, position=[[0.0, 0.0, 0.0]], heading=0.4)
        world.step(0.0)
        image = main_view(world).target.read().astype(np.float64) / 255
        images[label] = image.reshape(H, scale, W, scale, 3).mean(axis=(1, 3))
        world.close()
    sky = images["hard"][0, 0]
    mask = (np.abs(images["truth"] - sky).sum(axis=2) > 1e-3) | (np.abs(images["hard"] - sky).sum(axis=2) > 1e-3)
    assert 60 < mask.sum() < 600
    hard, soft = (psnr(images[k], images["truth"], mask) for k in ("hard", "soft"))
    assert soft > hard + 6.0 and soft > 22.0, (hard, soft)
    assert ssim(images["soft"], images["truth"], mask) > ssim(images["hard"], images["truth"], mask) + 0.1


def test_polygons_switch_to_impostors_at_the_activation_distance(template):
    for distance, polygons in ((4.9, 1), (5.1, 0)):
        world, _ = scene(template, activation=5.0, eye=(0.0, template[1].centre[1], distance),
                         target=(0.0, template[1].centre[1], 0.0))
        world.spawn(1, position=[[0.0, 0.0, 0.0]], heading=0.0)
        image = frame(world)
        draw = main_view(world).draw
        assert (draw.n_polygons, draw.n_impostors) == (polygons, 1 - polygons)
        assert crowd_pixels(image).sum() > 200
        world.close()


def test_camera_straight_above_and_inside_an_agent(template):
    for eye, target in (((0.0, 8.0, 0.0), (0.0, 0.0, 0.0)), ((0.0, 1.0, 0.0), (0.0, 1.0, 5.0))):
        world, _ = scene(template, eye=eye, target=target, activation=0.0)
        world.spawn(3, position=[[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.0, 0.5]], heading=[0.0, 1.0, 2.0])
        image = frame(world)
        assert np.isfinite(main_view(world).draw.impostors).all()
        if eye[1] > 5:  # straight above: the three agents are seen from the pole ring
            assert crowd_pixels(image).sum() > 30
            assert main_view(world).draw.n_impostors == 3
        world.close()


def test_zero_agents_draws_only_the_city(template):
    city = City([np.array([[-3.0, -3.0], [3.0, -3.0], [3.0, 3.0], [-3.0, 3.0]])], [4.0], [-30, -30, 30, 30])
    world, _ = scene(template, city=city, eye=(10.0, 8.0, 14.0))
    image = frame(world)
    draw = main_view(world).draw
    assert (draw.n_impostors, draw.n_polygons) == (0, 0)
    assert crowd_pixels(image).sum() > 500, "the building is drawn"
    world.close()


def test_far_from_the_origin_renders_without_jitter(template):
    """131072.3 is not a float32: the stored feet round (by up to 8 mm); rendering must depend only on the
    float64 differences from the eye, so the same stored feet seen from the same relative eye near the origin
    give the very same image."""
    offset = np.array([131072.3, 0.0, -131072.3])
    local = np.array([[0.0, 0, 0], [1.25, 0, -1.0], [-1.5, 0, 0.5], [0.5, 0, 2.0]])
    far = (offset + local).astype(np.float32)
    assert not np.array_equal(far.astype(np.float64) - offset, local), "the far feet did round"
    images = []
    for origin, feet in ((offset, far), (np.zeros(3), (far.astype(np.float64) - offset).astype(np.float32))):
        world, _ = scene(template, eye=origin + [3.0, 2.0, 12.0], target=origin + [0.0, 1.0, 0.0])
        world.spawn(4, position=feet, heading=[0.0, 1.0, 2.0, 3.0])
        images.append(frame(world))
        world.close()
    assert crowd_pixels(images[0]).sum() > 100
    assert np.array_equal(images[0], images[1])


def test_a_million_agents_do_not_fail(template):
    n = 1_000_000
    world, _ = scene(template, n=n, eye=(0.0, 150.0, 600.0), target=(0.0, 0.0, 0.0))
    rng = np.random.default_rng(0)
    position = np.zeros((n, 3), np.float32)
    position[:, [0, 2]] = rng.uniform(-500, 500, size=(n, 2))
    world.spawn(n, position=position, heading=rng.uniform(0, 6.28, n), anim_phase=rng.uniform(0, 1, n))
    image = frame(world)
    draw = main_view(world).draw
    assert draw.n_impostors + draw.n_polygons + draw.culled == n and draw.n_impostors > 100_000
    assert crowd_pixels(image).mean() > 0.05
    world.close()


def test_headless_demo_writes_frames_and_metrics(tmp_path, monkeypatch):
    from game.city_demo import main

    monkeypatch.setenv("THRONG_CACHE_DIR", str(tmp_path / "cache"))
    out = tmp_path / "demo"
    rc = main(["--headless", "--frames", "3", "--agents", "300", "--width", "96", "--height", "64",
               "--keyframes", "2", "--out", str(out)])
    assert rc == 0
    assert sorted(p.name for p in out.glob("frame_*.png")) == ["frame_0000.png", "frame_0001.png", "frame_0002.png"]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["agents"] == 300 and metrics["frames"] == 3 and len(metrics["per_frame"]) == 3
    first = metrics["per_frame"][0]
    assert first["frame_ms"] > 0 and {"ImpostorSelect", "GatherInstances", "ImpostorPass", "Goals"} <= set(first["systems_ms"])
    assert first["impostors"] + first["polygons"] + first["culled"] == 300
    assert metrics["crowd"]["inside_buildings"] == 0


def test_blended_mode_equals_nearest_on_a_sample_and_blends_between_samples(template):
    model, db = template
    layout = db.layout
    centre = np.array([0.0, db.centre[1], 0.0])
    step = 2 * math.pi / layout.azimuths
    images = {}
    for label, angle in (("on", 3 * step), ("between", 3.5 * step)):
        eye = centre + 12.0 * np.array([math.sin(angle), 0.0, math.cos(angle)])
        for blend in (False, True):
            world, _ = scene(template, eye=eye, target=centre, activation=0.0)
            world.resource(RenderSettings).blend = blend
            world.resource(RenderSettings).antialias = False  # blended mode's edges are hard: compare like with like
            world.spawn(1, position=[[0.0, 0.0, 0.0]], heading=0.0)
            images[label, blend] = frame(world)
            assert np.isfinite(images[label, blend]).all()
            world.close()
    on = np.abs(images["on", True] - images["on", False])
    assert on.max() <= 3, "on a sample direction the blend is that sample"
    between = np.abs(images["between", True] - images["between", False]).sum(axis=2)
    assert (between > 12).sum() > 10, "halfway between samples the blend differs from the nearest sample"
    assert crowd_pixels(images["between", True]).sum() > 0.6 * crowd_pixels(images["between", False]).sum()


def test_a_mirrored_database_draws_like_the_full_one_through_the_crowd_shader(template):
    """The walker is its own mirror image half a cycle later, so a mirrored record (pixels of its partner,
    U flipped, normals' x flipped in the shader) must look like the record baked directly."""
    model, full = template
    mirrored = bake(model, LatLongLayout(16, 4), BakeParams(image_size=64, distance=12.0, mirror=True), progress=False)
    assert mirrored.mirrored.any() and mirrored.info["stored"] < full.info["stored"]
    shown = 0
    for azimuth in (3.0 * 2 * math.pi / 16, 11.0 * 2 * math.pi / 16):  # views 3 and 11: one of them is mirrored
        eye = np.array([6 * math.sin(azimuth), 1.6, 6 * math.cos(azimuth)])
        images = []
        for db in (full, mirrored):
            world, _ = scene((model, db), eye=tuple(eye), target=(0.0, 0.9, 0.0), activation=0.0)
            world.spawn(1, position=[[0.0, 0.0, 0.0]], heading=0.0, anim_phase=0.3)  # full-resolution textures
            images.append(frame(world))
            record = int(main_view(world).draw.choice[0])
            shown += int(db.mirrored[record])
            world.close()
        mask = crowd_pixels(images[0]) | crowd_pixels(images[1])
        assert mask.sum() > 50
        assert np.abs(images[0] - images[1])[mask].mean() < 12, azimuth
    assert shown >= 1, "a mirrored record was drawn"


def test_the_demo_can_ask_for_a_mirrored_bake(tmp_path, monkeypatch):
    from game.city_demo import main

    monkeypatch.setenv("THRONG_CACHE_DIR", str(tmp_path / "cache"))
    out = tmp_path / "demo"
    assert main(["--headless", "--frames", "1", "--agents", "100", "--width", "96", "--height", "64",
                 "--keyframes", "2", "--mirror", "--out", str(out)]) == 0
    cached = list((tmp_path / "cache").glob("*.impostors.npz"))
    from engine.impostor.database import ImpostorDatabase

    from engine.character.procedural import CROWD

    assert len(cached) == len(CROWD), "the default crowd bakes each of its bodies"
    assert all(ImpostorDatabase.load(path).mirrored.any() for path in cached)
