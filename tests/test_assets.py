"""Real inputs as users bring them: a Z-up, +X-facing, centimetre character with a textured OBJ, OSM-style cities.

The character is made here the way an exporter writes one: six OBJ
keyframes sharing one .mtl and one PNG texture; the first keyframe is
crouched; the body faces +X (the nose is at +X, the feet swing along X).
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
import trimesh
from PIL import Image

from engine import AssetWarning, InvalidValueError
from engine.bake.__main__ import main as bake_main
from engine.character.spec import CharacterOptions, parse_character
from engine.character.template import load_template
from engine.city.model import METRES_PER_LEVEL, load_city
from engine.impostor.database import ImpostorDatabase


def parts(k: int) -> list[trimesh.Trimesh]:
    """Body, nose (at +X) and two feet (swinging along X) of keyframe k, in centimetres, Z up."""
    crouch = 0.6 if k == 0 else 1.0
    body = trimesh.creation.box(extents=(25, 40, 150 * crouch))
    body.apply_translation([0, 0, 20 + 75 * crouch])
    nose = trimesh.creation.box(extents=(8, 6, 6))
    nose.apply_translation([16, 0, 20 + 140 * crouch])
    swing = 0.0 if k == 0 else 18.0 * np.sin(2 * np.pi * (k - 1) / 5)
    feet = []
    for side, sign in ((-10, 1), (10, -1)):
        foot = trimesh.creation.box(extents=(26, 12, 20))
        foot.apply_translation([sign * swing, side, 10])
        feet.append(foot)
    return [body, nose, *feet]


def write_character(folder, toml: str | None = None):
    folder.mkdir(parents=True, exist_ok=True)
    texture = np.zeros((8, 8, 3), np.uint8)
    texture[:, :4] = (200, 40, 40)
    texture[:, 4:] = (40, 40, 200)
    Image.fromarray(texture).save(folder / "skin.png")
    (folder / "hero.mtl").write_text("newmtl hero\nKd 1 1 1\nmap_Kd skin.png\n")
    for k in range(6):
        mesh = trimesh.util.concatenate(parts(k))
        uv = (mesh.vertices[:, [0, 2]] - mesh.vertices[:, [0, 2]].min(0)) / np.ptp(mesh.vertices[:, [0, 2]], 0)
        lines = ["mtllib hero.mtl", "usemtl hero"]
        lines += [f"v {x:.4f} {y:.4f} {z:.4f}" for x, y, z in mesh.vertices]
        lines += [f"vt {u:.4f} {v:.4f}" for u, v in uv]
        lines += [f"f {a + 1}/{a + 1} {b + 1}/{b + 1} {c + 1}/{c + 1}" for a, b, c in mesh.faces]
        (folder / f"hero_{k:02d}.obj").write_text("\n".join(lines) + "\n")
    if toml is not None:
        (folder / "character.toml").write_text(toml)
    return folder


def check_upright_facing_and_height(model, height=1.75):
    v = model.vertices
    spans = v[:, :, 1].max(axis=1) - v[:, :, 1].min(axis=1)
    assert spans.max() == pytest.approx(height, rel=1e-5), "the tallest keyframe stands at the asked height"
    assert spans[0] < 0.8 * spans.max(), "keyframe 0 is the crouched one"
    extent = np.ptp(v.reshape(-1, 3), axis=0)
    assert extent[1] == extent.max(), "upright: longest along +Y"
    band = (v[1][:, 1] > 0.9 * spans[1]) & (v[1][:, 1] < 0.97 * spans[1])  # only the nose's corners (157-163 cm)
    nose = v[1][band]
    assert len(nose) == 8 and nose[:, 2].mean() > 0.1, "the nose is in front, along +Z"
    assert abs(nose[:, 0].mean()) < 0.01, "and not to a side"
    low = v[:, v[1, :, 1] < 0.1]
    assert np.ptp(low[:, :, 2], axis=0).max() > 3 * np.ptp(low[:, :, 0], axis=0).max(), "the feet swing along Z"


def test_third_party_character_with_command_line_options_only(tmp_path, monkeypatch):
    folder = write_character(tmp_path / "hero")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model, _ = load_template(str(folder))  # no options: lies on its side, faces +X
    messages = [str(w.message) for w in caught if issubclass(w.category, AssetWarning)]
    assert any("is its up axis right" in m for m in messages), messages
    model, db = load_template(f"{folder}:up=z,yaw=-90,height=1.75")
    assert db is None
    check_upright_facing_and_height(model)
    red = model.albedo[:, 0] > model.albedo[:, 2]
    assert red.any() and (~red).any(), "the texture was sampled into the albedo"

    monkeypatch.setenv("THRONG_CACHE_DIR", str(tmp_path / "cache"))
    out = tmp_path / "baked.npz"
    assert bake_main([str(folder), "--out", str(out), "--up", "z", "--yaw", "-90", "--height", "1.75",
                      "--size", "48", "--azimuths", "8", "--elevations", "3", "--quiet"]) == 0
    baked = ImpostorDatabase.load(out)
    check_upright_facing_and_height(baked.model)
    from game.city_demo import main

    assert main(["--headless", "--frames", "2", "--agents", "60", "--width", "96", "--height", "64",
                 "--character", f"{folder}:up=z,yaw=-90,height=1.75", "--out", str(tmp_path / "demo")]) == 0
    assert main(["--headless", "--frames", "2", "--agents", "60", "--width", "96", "--height", "64",
                 "--character", str(folder), "--character-up", "z", "--character-yaw", "-90",
                 "--out", str(tmp_path / "demo2")]) == 0


def test_third_party_character_with_a_character_toml_and_no_options(tmp_path, monkeypatch):
    folder = write_character(tmp_path / "hero", 'up = "z"\nyaw = -90\nheight = 1.75\n')
    with warnings.catch_warnings():
        warnings.simplefilter("error", AssetWarning)  # read right: no warning
        model, _ = load_template(str(folder))
    check_upright_facing_and_height(model)
    model, _ = load_template(f"{folder}:height=1.5")  # the command line wins over the file
    check_upright_facing_and_height(model, 1.5)
    monkeypatch.setenv("THRONG_CACHE_DIR", str(tmp_path / "cache"))
    out = tmp_path / "hero.npz"
    assert bake_main([str(folder), "--out", str(out), "--size", "48", "--azimuths", "8", "--elevations", "3",
                      "--quiet"]) == 0
    from game.city_demo import main

    demo = tmp_path / "demo"
    assert main(["--headless", "--frames", "2", "--agents", "60", "--width", "96", "--height", "64",
                 "--character", str(out), "--out", str(demo)]) == 0, "a baked database runs the demo as it is"
    metrics = json.loads((demo / "metrics.json").read_text())
    assert metrics["agents"] == 60 and metrics["error"] is None


def test_facing_and_up_warnings_and_bad_character_options(tmp_path):
    folder = write_character(tmp_path / "hero")
    with pytest.warns(AssetWarning, match="feet swing along x"):
        load_template(f"{folder}:up=z")
    for spec, message in ((f"{folder}:up=w", "up axis must be one of"), (f"{folder}:yaw=left", "not a number"),
                          (f"{folder}:height=-2", "must be > 0"), (f"{folder}:colour=3", "unknown character option"),
                          ("default:tall:height=2", "walker takes no options")):
        with pytest.raises(InvalidValueError, match=message):
            load_template(spec)
    (folder / "character.toml").write_text('up = 3\n')
    with pytest.raises(InvalidValueError, match="character.toml: character up axis"):
        load_template(str(folder))
    assert parse_character("default:tall") == ("default:tall", CharacterOptions())
    assert CharacterOptions(height=2.0).over(CharacterOptions(scale=0.01)) == CharacterOptions(height=2.0)


def test_missing_texture_and_missing_material_library_warn_instead_of_failing(tmp_path):
    folder = write_character(tmp_path / "hero")
    (folder / "skin.png").unlink()
    with pytest.warns(AssetWarning, match="names the texture 'skin.png', which is missing"):
        model, _ = load_template(f"{folder}:up=z,yaw=-90")
    assert np.isfinite(model.albedo).all()
    (folder / "hero.mtl").unlink()
    with pytest.warns(AssetWarning, match="material library 'hero.mtl', which is missing"):
        load_template(f"{folder}:up=z,yaw=-90")


def test_npz_character_fps_gives_the_cycle_and_uv_without_texture_warns(tmp_path):
    box = trimesh.creation.box(extents=(0.4, 1.7, 0.3))
    frames = np.stack([box.vertices + [0, 0, 0.01 * k] for k in range(10)])
    np.savez(tmp_path / "c.npz", vertices=frames, faces=box.faces, fps=np.float64(20.0),
             uv=np.zeros((len(box.vertices), 2)))
    with pytest.warns(AssetWarning, match="has 'uv' but no 'texture'"):
        model, _ = load_template(str(tmp_path / "c.npz"))
    assert model.cycle_length == pytest.approx(1.3 * 10 / 20), "half a second of walking at 1.3 m/s"
    with pytest.warns(AssetWarning):
        model, _ = load_template(f"{tmp_path / 'c.npz'}:cycle_length=0.9")
    assert model.cycle_length == pytest.approx(0.9), "an explicit cycle length wins over the file's fps"


def osm_feature(i, ring, **props):
    return {"type": "Feature", "id": f"way/{i}", "properties": props,
            "geometry": {"type": "Polygon", "coordinates": [ring + [ring[0]]]}}


def square(x, y, s=10.0):
    return [[x, y], [x + s, y], [x + s, y + s], [x, y + s]]


def test_a_geojson_city_with_mixed_height_forms_loads_and_runs_in_the_demo(tmp_path, monkeypatch):
    features = [osm_feature(0, square(0, 0), height=12), osm_feature(1, square(20, 0), height="15"),
                osm_feature(2, square(40, 0), height="9 m"), osm_feature(3, square(0, 20), height="40 ft"),
                osm_feature(4, square(20, 20), **{"building:levels": "4"}),
                osm_feature(5, square(40, 20), **{"building:levels": 2, "building": "yes"})]
    path = tmp_path / "osm.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "features": features}))
    city = load_city(path)
    assert city.heights.tolist() == pytest.approx([12.0, 15.0, 9.0, 40 * 0.3048, 4 * METRES_PER_LEVEL,
                                                   2 * METRES_PER_LEVEL])
    monkeypatch.setenv("THRONG_CACHE_DIR", str(tmp_path / "cache"))
    from game.city_demo import main

    assert main(["--headless", "--frames", "2", "--agents", "80", "--width", "96", "--height", "64",
                 "--keyframes", "2", "--city", str(path), "--out", str(tmp_path / "demo")]) == 0
    for bad, message in (({"height": None}, "feature 0 \\(way/0\\) has neither"),
                         ({"height": "tall"}, "height 'tall' is not a number with a unit"),
                         ({"height": "12 furlongs"}, "not a number with a unit"),
                         ({"building:levels": "many"}, "building:levels 'many' is not a number"),
                         ({"height": -3}, "must be a positive length")):
        path.write_text(json.dumps({"type": "FeatureCollection", "features": [osm_feature(0, square(0, 0), **bad)]}))
        with pytest.raises(InvalidValueError, match=message):
            load_city(path)


def test_npz_city_axes_match_geojson_and_errors_list_the_keys(tmp_path):
    ring = np.array(square(0, 0, 4) + square(10, 30, 4), float)
    np.savez(tmp_path / "map.npz", rings=ring, offsets=[0, 4, 8], heights=[5.0, 7.0])
    feature = [osm_feature(0, square(0, 0, 4), height=5.0), osm_feature(1, square(10, 30, 4), height=7.0)]
    (tmp_path / "map.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": feature}))
    a, b = load_city(tmp_path / "map.npz"), load_city(tmp_path / "map.geojson")
    for fa, fb in zip(a.footprints, b.footprints):
        np.testing.assert_allclose(fa, fb)
    np.savez(tmp_path / "bad.npz", rings=ring, heights=[5.0, 7.0])
    with pytest.raises(InvalidValueError, match=r"lacks \['offsets'\]: a city .npz holds rings"):
        load_city(tmp_path / "bad.npz")


def test_a_z_up_mesh_city_loads_with_city_up_and_warns_without(tmp_path):
    tower = trimesh.creation.box(extents=(10, 10, 30))  # Z up: 30 m tall along z
    tower.apply_translation([0, 0, 15])
    ground = trimesh.creation.box(extents=(80, 80, 0.1))
    trimesh.util.concatenate([tower, ground]).export(tmp_path / "town.obj")
    with pytest.warns(AssetWarning, match="is its up axis right"):
        wrong = load_city(tmp_path / "town.obj")
    assert wrong.size[1] < 40
    right = load_city(tmp_path / "town.obj", up="z")
    assert right.size == pytest.approx((80.0, 80.0))
    from engine.city.heightmap import render_heightmap

    assert render_heightmap(right, 0.5).heights.max() == pytest.approx(30.0, abs=0.2)
