"""The open render stage: instance layout, shader files and hooks, passes, views, layouts, one light.

Outside plugins (tests/outside/crowd_tint.py, crowd_glow.py) add columns,
instance attributes, shader hooks and passes with no engine edit; two
views draw one scene; a layout defined here goes through selection and
drawing; selection is checked against its numpy reference.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.ndimage import binary_erosion

from engine import InvalidValueError, ShaderError, World
from engine.character.procedural import WalkerSpec, make_walker
from engine.city.heightmap import geometry_heightmap
from engine.city.model import City, load_city
from engine.city.procedural import make_city
from engine.image_metrics import psnr
from engine.impostor.baker import BakeParams, bake
from engine.impostor.layouts import HALF_PI, LatLongLayout, OctahedralLayout, ViewLayout, angle_between
from engine.render.crowd_gpu import sample_table_glsl
from engine.render.crowd import RenderSettings
from engine.render.frame import SKY, RenderTarget, View, Views
from engine.render.lighting import Sunlight
from engine.render.shader_library import ShaderHook, ShaderHooks, build_program
from engine.render.view import Camera, OrthoCamera
from game.camera_paths import PATHS, CameraGuide, path_point
from systems.impostor_select import kernels
from systems.impostor_select.reference import select as reference_select
from systems.impostor_select.reference import texture_level
from systems.rendering import PASSES, RenderPlugin, main_view
from tests.outside.crowd_glow import HALO_COLOUR, GlowPlugin
from tests.outside.crowd_tint import RING_COLOUR, TintPlugin

W, H = 160, 120


@pytest.fixture(scope="module")
def template():
    model = make_walker(WalkerSpec(detail=12, keyframes=4))
    return model, bake(model, LatLongLayout(16, 4), BakeParams(image_size=64, distance=12.0), progress=False)


def scene(template, plugins=(), n=1, eye=(0.0, 6.0, 9.0), target=(0.0, 0.8, 0.0), activation=0.0, db=None,
          size=(W, H), **kw):
    model, default_db = template
    world = World(seed=0, capacity=max(n, 1))
    world.add_plugin(RenderPlugin(width=size[0], height=size[1], model=model, db=db or default_db, palettes=4,
                                  settings=RenderSettings(activation=activation, **kw)))
    for plugin in plugins:
        world.add_plugin(plugin)
    camera = main_view(world).camera
    camera.eye, camera.target = np.array(eye, float), np.array(target, float)
    return world


def frame(world, view="main"):
    world.step(0.0)
    return world.resource(Views)[view].target.read().astype(np.int64)


def near(image, colour, tolerance=40):
    return np.abs(image - np.round(np.array(colour) * 255)).sum(axis=2) < tolerance


def agent_pixels(image):
    sky = np.round(np.array(SKY) * 255).astype(np.int64)
    return (np.abs(image - sky).sum(axis=2) > 6) & ~near(image, RING_COLOUR) & ~near(image, HALO_COLOUR)


# -- outside plugins: attribute, hook, pass --------------------------------------------------------------
def test_tint_plugin_tints_agents_and_draws_rings_under_them(template):
    plain = scene(template, antialias=False)  # hard edges: no agent pixel mixes in the sky's colour
    plain.spawn(1, position=[[0.0, 0.0, 0.0]])
    before = frame(plain)
    tinted = scene(template, plugins=[TintPlugin()], antialias=False)
    tinted.spawn(1, position=[[0.0, 0.0, 0.0]], tint=[[1.0, 0.0, 0.0]])
    after = frame(tinted)
    assert "RingPass" in [s.label() for s in tinted.active_systems]
    pixels = after[agent_pixels(after)]
    assert len(pixels) > 40
    assert pixels[:, 1:].max() <= 2 and pixels[:, 0].max() > 40, "tint (1, 0, 0) leaves only red"
    assert agent_pixels(before).sum() > 40 and before[agent_pixels(before)][:, 1].max() > 40
    ring = near(after, RING_COLOUR)
    assert ring.sum() > 20 and near(before, RING_COLOUR).sum() == 0
    ys, xs = np.nonzero(ring)
    camera = main_view(tinted).camera
    clip = camera.view_proj_rel() @ np.r_[-camera.eye, 1.0]  # the agent's feet at the origin
    fx, fy = (clip[0] / clip[3] * 0.5 + 0.5) * W, (1 - (clip[1] / clip[3] * 0.5 + 0.5)) * H
    assert abs(xs.mean() - fx) < 4 and abs(ys.mean() - fy) < 4, "the ring is centred on the feet"
    plain.close()
    tinted.close()


def test_two_outside_plugins_compose_in_one_world(template):
    world = scene(template, plugins=[TintPlugin(), GlowPlugin()], n=2, antialias=False)  # hard edges, as above
    world.spawn(2, position=[[-1.5, 0.0, 0.0], [1.5, 0.0, 0.0]], tint=[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
                glow=[0.0, 1.0])
    image = frame(world)
    left, right = image[:, : W // 2], image[:, W // 2:]
    lp, rp = left[agent_pixels(left)], right[agent_pixels(right)]
    assert lp[:, 1:].max() <= 2, "the red agent has no glow"
    assert rp[:, 0].max() <= 2 and rp[:, 2].mean() > 40, "the green agent glows blue: both hooks ran"
    assert near(left, RING_COLOUR).sum() > 10 and near(right, RING_COLOUR).sum() > 10
    assert near(left, HALO_COLOUR).sum() == 0 and near(right, HALO_COLOUR).sum() > 10
    order = [s.label() for s in world.active_systems]
    assert order.index("CityPass") < order.index("RingPass") < order.index("PolygonPass")
    assert order.index("HaloPass") > order.index("ImpostorPass")
    world.close()


def test_demo_with_the_tint_plugin_writes_different_frames(tmp_path, monkeypatch):
    from game.city_demo import main

    monkeypatch.setenv("THRONG_CACHE_DIR", str(tmp_path / "cache"))
    common = ["--headless", "--frames", "1", "--agents", "300", "--width", "240", "--height", "160",
              "--keyframes", "2"]
    assert main(common + ["--out", str(tmp_path / "plain")]) == 0
    assert main(common + ["--out", str(tmp_path / "tint"), "--plugin", "tests.outside.crowd_tint:TintPlugin"]) == 0
    from PIL import Image

    a = np.asarray(Image.open(tmp_path / "plain" / "frame_0000.png"), np.int64)
    b = np.asarray(Image.open(tmp_path / "tint" / "frame_0000.png"), np.int64)
    changed = np.abs(a - b).sum(axis=2) > 10
    assert changed.sum() > 20 and near(b, RING_COLOUR).sum() > 0


# -- views ------------------------------------------------------------------------------------------------
def project(camera, points, width, height):
    clip = np.c_[points - camera.eye, np.ones(len(points))] @ camera.view_proj_rel().T
    ndc = clip[:, :2] / clip[:, 3:4]
    return (ndc[:, 0] * 0.5 + 0.5) * width, (1 - (ndc[:, 1] * 0.5 + 0.5)) * height


def test_one_scene_through_a_perspective_and_an_orthographic_view(template):
    world = scene(template, n=3, eye=(4.0, 5.0, 14.0), target=(0.0, 0.8, 0.0))
    feet = np.array([[-3.0, 0.0, -2.0], [0.0, 0.0, 0.0], [3.5, 0.0, 2.5]])
    world.spawn(3, position=feet, heading=[0.0, 1.0, 2.0])
    top = OrthoCamera(eye=np.array([0.0, 30.0, 0.0]), target=np.zeros(3), up=np.array([0.0, 0.0, -1.0]),
                      width=120, height=120, half_height=6.0)
    world.resource(Views).add(View("top", top, RenderTarget(world.resource(Views).main.target.ctx, 120, 120)))
    world.step(0.0)
    views = world.resource(Views)
    for view in views:
        image = view.target.read().astype(np.int64)
        mask = agent_pixels(image)
        assert view.draw.n_impostors + view.draw.n_polygons == 3
        lift = np.array([0.0, 0.9, 0.0]) if not view.camera.orthographic else np.zeros(3)
        xs, ys = project(view.camera, feet + lift, view.target.width, view.target.height)
        for x, y in zip(xs, ys):
            x0, y0 = int(round(x)), int(round(y))
            window = mask[max(y0 - 3, 0): y0 + 4, max(x0 - 3, 0): x0 + 4]
            assert window.any(), f"{view.name}: no agent pixel near its projection ({x:.0f}, {y:.0f})"
    top_image = views["top"].target.read().astype(np.int64)
    assert agent_pixels(top_image).sum() < 0.2 * top_image.shape[0] * top_image.shape[1]
    world.close()


# -- a third view layout, defined here only -----------------------------------------------------------------
class RingOnlyLayout(ViewLayout):
    """One ring of ``n`` azimuths at the horizon: every elevation maps to it (a layout no engine file knows)."""

    kind = "test-ring"
    lod_levels = 1

    def __init__(self, n: int = 12) -> None:
        self.n = n

    @property
    def count(self) -> int:
        return self.n

    def encode(self, directions, lod=None):
        d = np.asarray(directions, np.float64).reshape(-1, 3)
        phi = np.mod(np.arctan2(d[:, 0], d[:, 2]), 2 * math.pi)
        return (np.floor(phi / (2 * math.pi / self.n) + 0.5).astype(np.int32)) % self.n

    def decode(self, indices):
        phi = np.asarray(indices, np.float64).reshape(-1) * 2 * math.pi / self.n
        return np.stack([np.sin(phi), np.zeros_like(phi), np.cos(phi)], axis=1)

    def boundary(self, per_edge):
        half = math.pi / self.n
        phi = np.arange(self.n)[:, None] * 2 * math.pi / self.n + np.linspace(-half, half, 4 * per_edge)[None]
        theta = np.linspace(0.0, HALF_PI, 4 * per_edge)[None] * np.ones((self.n, 1))
        return np.stack([np.cos(theta) * np.sin(phi), np.sin(theta), np.cos(theta) * np.cos(phi)], axis=-1)

    def params(self):
        return {"kind": self.kind, "n": self.n}

    def groups(self):
        return np.zeros(self.n, np.int32)

    def mirror(self, indices):
        return ((self.n - np.asarray(indices)) % self.n).astype(np.int32)


def test_a_layout_defined_in_a_test_goes_through_selection_and_drawing():
    model = make_walker(WalkerSpec(detail=10, keyframes=2))
    layout = RingOnlyLayout(12)
    db = bake(model, layout, BakeParams(image_size=48, distance=12.0), progress=False)
    world = scene((model, db), n=2, eye=(0.0, 1.0, 10.0), target=(0.0, 1.0, 0.0))
    world.spawn(2, position=[[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]], heading=[0.0, math.pi / 2])
    for blend in (False, True):
        world.resource(RenderSettings).blend = blend  # no blend function: blended mode shows the nearest sample
        image = frame(world)
        draw = main_view(world).draw
        assert draw.n_impostors == 2
        records = draw.choice[draw.impostor_rows[:2]]
        camera = main_view(world).camera
        for row, record in zip(draw.impostor_rows[:2], records):
            p = world.agents["position"][row].astype(np.float64)
            v = camera.eye - (p + [0.0, db.centre[1], 0.0])
            h = float(world.agents["heading"][row])
            local = np.array([v[0] * math.cos(h) - v[2] * math.sin(h), v[1], v[0] * math.sin(h) + v[2] * math.cos(h)])
            assert record == layout.encode(local[None])[0]
        assert agent_pixels(image).sum() > 100
    world.close()


# -- shader files ------------------------------------------------------------------------------------------
def test_a_shader_compile_error_names_the_file_and_line(template):
    world = scene(template)
    hooks = world.resource(ShaderHooks)
    hooks.add(ShaderHook("fragment", "modulate_colour", "lit *= undefined_thing;", owner="broken"))
    world.spawn(1, position=[[0.0, 0.0, 0.0]])
    with pytest.raises(ShaderError, match=r"<broken hook modulate_colour>:1.*undefined_thing"):
        world.step(0.0)
    world.close()
    ctx = main_view(world).target.ctx
    source = (Path(__file__).resolve().parent.parent / "engine/render/shaders/impostor.vert").read_text()
    line = next(k for k, text in enumerate(source.splitlines(), 1) if "forward_instance();" in text)
    with pytest.raises(ShaderError, match=rf"impostor\.vert:{line}: error: no function with name 'forward_instance'"):
        build_program(ctx, "impostor", "impostor.vert", "impostor.frag", {"instance_inputs": "",
                                                                          "instance_varyings": "",
                                                                          "layout_blend": "",
                                                                          "sample_table": sample_table_glsl()})
    with pytest.raises(ShaderError, match="no shader file 'missing.vert'"):
        build_program(ctx, "x", "missing.vert", "city.frag")


def test_the_draw_passes_are_listed_in_order_in_the_render_plugin(template):
    world = scene(template)
    world.finalize()
    labels = [s.label() for s in world.active_systems]
    assert [labels.index(p.label()) for p in PASSES] == sorted(labels.index(p.label()) for p in PASSES)
    assert [p.label() for p in PASSES] == ["ClearPass", "CityPass", "PolygonPass", "ImpostorPass"]
    world.close()


# -- selection: kernel against reference --------------------------------------------------------------------
@pytest.mark.parametrize("layout", [LatLongLayout(16, 4), OctahedralLayout(8)], ids=["latlong", "octahedral"])
@pytest.mark.parametrize("ortho", [False, True])
def test_selection_kernels_match_the_numpy_reference(layout, ortho):
    rng = np.random.default_rng(3)
    n = 4000
    position = np.zeros((n, 3), np.float32)
    position[:, [0, 2]] = rng.uniform(-80, 80, (n, 2)) + 131072.3  # far from the origin, not exact in float32
    position[:3] = position[0]  # three agents on one spot
    heading = rng.uniform(-10, 10, n).astype(np.float32)
    heading[3], heading[4] = 0.0, 2 * math.pi  # wrap-around
    phase = rng.uniform(0, 1, n).astype(np.float32)
    phase[5] = np.float32(0.99999994)
    eye = np.array([131072.3, 30.0, 131072.3 - 90.0])
    position[6] = [eye[0], 0.0, eye[2] + 20.0]  # straight below the eye's line, near
    camera = (OrthoCamera(eye=eye, target=eye + [0.0, -30.0, 60.0], half_height=60.0) if ortho else
              Camera(eye=eye, target=eye + [0.0, -30.0, 90.0]))
    planes = camera.frustum_planes_rel()
    towards = -camera.direction() if ortho else np.zeros(3)
    keyframes, templates = 4, 3
    record_page = np.zeros(templates * keyframes * layout.count, np.int32)  # templates as blocks of keyframes
    record_page[rng.choice(len(record_page), 5, replace=False)] = -1  # empty records are culled
    template = rng.integers(0, templates, n).astype(np.int32)
    template[7], template[8] = 5, -2  # outside the set: template 0, never a record out of range
    lod = RenderSettings().lod_d2(layout.lod_levels)
    kind, choice = np.zeros(n, np.int8), np.zeros(n, np.int32)
    local, far, view = np.zeros((n, 3), np.float32), np.zeros(n, np.int8), np.zeros(n, np.int32)
    level = np.zeros(n, np.int32)
    hidden = (rng.random(n) < 0.2).astype(np.uint8)  # the culler's flags: occluded where inside the frustum
    rules = kernels.SelectRules(centre_y=0.9, radius=1.0, activation=45.0, lod_d2=lod, mesh_d2=np.array([100.0, 900.0]),
                                keyframes=keyframes, templates=templates, texel_ratio=np.full(templates, 0.01),
                                ortho_ratio=np.full(templates, 3.0), max_level=3, ring_step=0.0)
    kernels.classify(position, heading, phase, template, hidden, kernels.Eye(eye, towards, planes), rules, kind, choice,
                     local, far, level)
    layout.encode_far(local, far, kind == kernels.IMPOSTOR, view)
    starts = np.zeros(2, np.int64), np.zeros(keyframes + 1, np.int64)
    imp_rows, poly_rows = np.zeros(n, np.int32), np.zeros(n, np.int32)
    record_page_pages = np.where(record_page < 0, -1, 0).astype(np.int32)
    merged = templates * keyframes
    starts = np.zeros(2, np.int64), np.zeros(3 * merged + 1, np.int64)
    m_imp, m_poly = kernels.group(kind, choice, view, layout.count, record_page_pages, 1, merged, imp_rows,
                                  poly_rows, *starts, level)
    ref_kind, ref_choice = reference_select(position, heading, phase, eye, towards, planes, 0.9, 1.0, 45.0, lod,
                                            layout, keyframes, record_page_pages, hidden, template, templates)
    assert np.array_equal(kind, ref_kind)
    assert (kind == kernels.OCCLUDED).sum() > 0
    shown = (kind != kernels.CULLED) & (kind != kernels.OCCLUDED)
    assert np.array_equal(choice[shown], ref_choice[shown])
    assert m_imp == (kind == kernels.IMPOSTOR).sum() and m_poly == (kind == kernels.POLYGON).sum() > 0
    assert set(imp_rows[:m_imp]) == set(np.flatnonzero(kind == kernels.IMPOSTOR))
    keys = level[poly_rows[:m_poly]] * merged + choice[poly_rows[:m_poly]]
    assert (np.diff(keys) >= 0).all(), "polygons grouped by (mesh level, template, keyframe)"
    clipped = np.where((template >= 0) & (template < templates), template, 0)
    imp = kind == kernels.IMPOSTOR
    assert np.array_equal(choice[imp] // (keyframes * layout.count), clipped[imp]), "each agent its template's block"
    assert set(clipped[imp]) == {0, 1, 2}
    poly = kind == kernels.POLYGON
    d2p = ((position[poly].astype(np.float64) + [0.0, 0.9, 0.0] - eye) ** 2).sum(axis=1)
    assert np.array_equal(level[poly], (d2p[:, None] > np.array([100.0, 900.0])).sum(axis=1)), "mesh by distance"
    assert 0 < m_imp < n and (kind == kernels.CULLED).sum() > 0
    imp = kind == kernels.IMPOSTOR
    d2 = ((position[imp].astype(np.float64) + [0.0, 0.9, 0.0] - eye) ** 2).sum(axis=1)
    expected = texture_level(d2, ortho, 0.01, 3.0, 3)
    assert np.array_equal(level[imp], expected) and len(set(expected.tolist())) >= (1 if ortho else 2)


def test_blending_works_for_the_octahedral_layout():
    model = make_walker(WalkerSpec(detail=10, keyframes=2))
    layout = OctahedralLayout(8)
    db = bake(model, layout, BakeParams(image_size=64, distance=12.0), progress=False)
    centre = np.array([0.0, db.centre[1], 0.0])
    on = layout.decode([layout.encode(np.array([[0.3, 0.4, 0.85]]))[0]])[0]
    between = layout.decode([9])[0] + layout.decode([10])[0]  # halfway between two neighbouring samples
    images = {}
    for label, direction in (("on", on), ("between", between / np.linalg.norm(between))):
        for blend in (False, True):
            world = scene((model, db), eye=centre + 12.0 * direction, target=centre, blend=blend, size=(320, 240),
                          antialias=False)  # blended mode's edges are hard: compare like with like
            world.spawn(1, position=[[0.0, 0.0, 0.0]])
            images[label, blend] = frame(world)
            world.close()
    assert np.abs(images["on", True] - images["on", False]).max() <= 3, "on a sample the blend is that sample"
    assert (np.abs(images["between", True] - images["between", False]).sum(axis=2) > 12).sum() > 10


# -- one lighting model -------------------------------------------------------------------------------------
def test_gl_lighting_matches_the_python_reference_on_the_city_ground(template):
    ground = City([], [], [-30, -30, 30, 30])
    model, db = template
    world = World(seed=0)
    world.insert(ground)
    light = Sunlight(direction=[0.2, 0.6, -0.3])
    world.insert(light)
    world.add_plugin(RenderPlugin(width=W, height=H, model=model, db=db, palettes=4))
    camera = main_view(world).camera
    camera.eye, camera.target = np.array([0.0, 10.0, 10.0]), np.zeros(3)
    image = frame(world)
    from engine.render.city_gpu import GROUND

    expected = np.clip(light.shade(np.array(GROUND), np.array([0.0, 1.0, 0.0])), 0, 1) * 255
    assert np.abs(image[H // 2, W // 2] - expected).max() <= 1.5
    world.close()


def test_polygons_and_impostors_agree_at_the_activation_distance_off_sample():
    """Mean colour of the agent's pixels, polygons against impostors under the shared light, at 1:1 scale.

    Off-sample directions a quarter to a half step away from the nearest sample. The mean is taken over
    the pixels both renders cover (a silhouette shift is a geometric error, not a lighting one). Blended
    mode within 2%; the nearest sample, which shows the body from up to half a step away, within 4%.
    """
    model = make_walker(WalkerSpec(detail=12, keyframes=2))
    size = 160
    db = bake(model, LatLongLayout(32, 8), BakeParams(image_size=size, distance=12.0), progress=False)
    template = (model, db)
    centre = np.array([0.0, db.centre[1], 0.0])
    # the screen size at which the bake's pixels map 1:1 onto the screen at the activation distance
    height = int(round(size * math.tan(Camera().fovy / 2) / math.tan(math.asin(db.radius / db.params["distance"]))))
    report = []
    for k, (azimuth, elevation) in enumerate(((3.0, 3.0), (101.0, 19.0), (200.0, 40.0), (290.0, 55.0))):
        a, e = math.radians(azimuth), math.radians(elevation)
        eye = centre + db.params["distance"] * np.array([math.cos(e) * math.sin(a), math.sin(e),
                                                          math.cos(e) * math.cos(a)])
        result = {}
        for label, activation, blend in (("polygons", 1e9, False), ("nearest", 0.0, False), ("blended", 0.0, True)):
            world = scene(template, eye=eye, target=centre, activation=activation, size=(height, height), blend=blend)
            world.spawn(1, position=[[0.0, 0.0, 0.0]], palette=k % 4)
            image = frame(world)
            mask = agent_pixels(image)
            result[label] = (image, mask)
            world.close()
        reference, ref_mask = result["polygons"]
        for label in ("nearest", "blended"):
            image, mask = result[label]
            both = mask & ref_mask  # the agent's pixels in both renders (silhouette shifts are geometry, not light)
            inside = binary_erosion(both) if label == "nearest" else both  # antialiased edges mix in the sky
            base, mean = reference[inside].mean(axis=0), image[inside].mean(axis=0)
            error = float(np.abs(mean - base).max() / base.mean())
            report.append((azimuth, elevation, label, error, psnr(image / 255, reference / 255, mask | ref_mask)))
            assert both.sum() > 0.8 * ref_mask.sum()
    for azimuth, elevation, label, error, score in report:
        print(f"az {azimuth:5.1f} el {elevation:4.1f} {label:8} mean colour error {error:6.2%}  PSNR {score:5.1f} dB")
    assert max(r[3] for r in report if r[2] == "blended") <= 0.02
    assert max(r[3] for r in report if r[2] == "nearest") <= 0.04


# -- demo camera paths --------------------------------------------------------------------------------------
def city_cases(tmp_path):
    feature = lambda x, z, w, d, h: {"type": "Feature", "properties": {"height": h}, "geometry": {
        "type": "Polygon", "coordinates": [[[x, z], [x + w, z], [x + w, z + d], [x, z + d], [x, z]]]}}
    features = [feature(x, z, 14, 14, 9 + (x + z) % 13) for x in range(-60, 60, 20) for z in range(-60, 60, 20)]
    (tmp_path / "grid.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": features}))
    towers = [trimesh.creation.box(extents=(10, 30, 10)) for _ in range(9)]
    for k, box in enumerate(towers):
        box.apply_translation([(k % 3 - 1) * 25.0, 15.0, (k // 3 - 1) * 25.0])
    ground = trimesh.Trimesh([[-45, 0, -45], [45, 0, -45], [45, 0, 45], [-45, 0, 45]], [[0, 2, 1], [0, 3, 2]])
    trimesh.util.concatenate([*towers, ground]).export(tmp_path / "towers.obj")
    return [("default", make_city(seed=0)), ("geojson", load_city(tmp_path / "grid.geojson")),
            ("mesh", load_city(tmp_path / "towers.obj"))]


def test_camera_paths_never_put_the_eye_inside_a_building(tmp_path):
    """Eye at least 1.9 m above every heightmap sample within 1.5 m of it, on every path, in three kinds of city."""
    ring = np.array([(r * math.cos(a), r * math.sin(a)) for r in (0.0, 0.5, 1.0, 1.5)
                     for a in np.linspace(0, 2 * math.pi, 16, endpoint=False)])
    for name, city in city_cases(tmp_path):
        heightmap = geometry_heightmap(city, 0.5)
        guide = CameraGuide(heightmap)
        for path in PATHS:
            lowest = np.inf
            for t in np.linspace(0.0, 1.0, 240, endpoint=False):
                eye, _ = path_point(path, t, city.bounds, guide)
                assert np.isfinite(eye).all()
                around = heightmap.sample(eye[0] + ring[:, 0], eye[2] + ring[:, 1])
                lowest = min(lowest, eye[1] - np.where(np.isfinite(around), around, 0.0).max())
            assert lowest >= 1.9, (name, path, lowest)
        if name == "geojson":
            oval = [path_point("oval", t, city.bounds)[0] for t in np.linspace(0, 1, 240, endpoint=False)]
            inside = [heightmap.sample(np.array([e[0]]), np.array([e[2]]))[0] > e[1] for e in oval]
            assert any(inside), f"{name}: the unguided oval would enter a building (the case the guide fixes)"


def test_a_layout_whose_encode_returns_bad_indices_is_refused_before_any_kernel():
    class Broken(RingOnlyLayout):
        kind = "test-broken"

        def encode(self, directions, lod=None):
            return np.full(len(np.asarray(directions).reshape(-1, 3)), 10**6, np.int32)

    layout = Broken(12)
    local = np.tile(np.float32([0.0, 0.0, 1.0]), (4, 1))
    with pytest.raises(InvalidValueError, match=r"encode returned sample indices outside 0..11"):
        layout.encode_far(local, np.zeros(4, np.int8), np.ones(4, bool), np.zeros(4, np.int32))


def test_the_thesis_group_rule_follows_the_elevation_ring():
    layout = LatLongLayout(32, 8)  # rings 12.86 degrees apart
    elevations = np.radians([2.0, 13.0, 27.0, 38.0, 55.0, 89.0])
    n = len(elevations)
    eye = np.zeros(3)
    position = np.zeros((n, 3), np.float32)
    position[:, 0] = (-30.0 * np.cos(elevations)).astype(np.float32)  # the eye sees each agent from that elevation
    position[:, 1] = (-30.0 * np.sin(elevations) - 0.9).astype(np.float32)
    no_culling = np.zeros((6, 4))  # every plane test passes: 0 >= -radius
    out = [np.zeros(n, np.int8), np.zeros(n, np.int32), np.zeros((n, 3), np.float32), np.zeros(n, np.int8),
           np.zeros(n, np.int32)]
    rules = kernels.SelectRules(centre_y=0.9, radius=1.0, activation=0.0,
                                lod_d2=RenderSettings(group_rule="elevation").lod_d2(layout.lod_levels),
                                mesh_d2=np.zeros(0), keyframes=2, templates=1, texel_ratio=np.zeros(1),
                                ortho_ratio=np.zeros(1), max_level=0, ring_step=layout.elevation_ring_step())
    kernels.classify(position, np.zeros(n, np.float32), np.zeros(n, np.float32), np.zeros(0, np.int32),
                     np.zeros(0, np.uint8), kernels.Eye(eye, np.zeros(3), no_culling), rules, *out)
    assert out[3].tolist() == [3, 2, 1, 1, 0, 0], "ring 0: group 0 only; 1: 0-1; 2-3: 0-2; higher: all"
    assert OctahedralLayout(8).elevation_ring_step() == 0.0, "a layout without rings has no such rule"


def test_a_database_baked_from_another_template_is_refused(template):
    model, db = template
    other = make_walker(WalkerSpec(detail=8, keyframes=2))
    world = World(seed=0)
    with pytest.raises(InvalidValueError, match="was not baked from"):
        world.add_plugin(RenderPlugin(width=W, height=H, model=other, db=db))
    world.close()


def test_buffer_layout_pads_the_attributes_a_program_does_not_read():
    from engine.gl import buffer_layout

    class Program:
        def __contains__(self, name):
            return name in ("in_a", "in_c")

    assert buffer_layout(Program(), [("3f", "in_a"), ("3f", "in_b"), ("1i", "in_c")], "/i") == \
        ("3f 12x 1i/i", ["in_a", "in_c"])
