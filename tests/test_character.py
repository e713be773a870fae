"""Characters: the procedural walker and loading user keyframes."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from engine import InvalidValueError
from engine.character.loader import load_character
from engine.character.model import REGION_NAMES, CharacterModel, vertex_normals
from engine.character.procedural import VARIANTS, WalkerSpec, make_walker


@pytest.fixture(scope="module")
def walker():
    return make_walker()


def test_default_walker_proportions_and_budget(walker):
    assert walker.keyframes >= 16
    assert 10_000 <= walker.triangles <= 25_000
    lo, hi = walker.bounds()
    assert hi[1] == pytest.approx(1.75, abs=0.01)
    assert (walker.vertices[:, :, 1].min(axis=1) == 0).all(), "a foot touches the ground in every keyframe"
    assert abs(lo[0] + hi[0]) < 1e-5, "centred on the vertical axis"
    assert set(np.unique(walker.region)) == set(range(len(REGION_NAMES)))
    assert 1.0 < walker.cycle_length < 2.0, "a walk cycle of two steps is about 1.3 m"


def test_walker_is_deterministic_and_loops(walker):
    again = make_walker()
    assert again.content_hash() == walker.content_hash()
    first, last = walker.vertices[0], walker.vertices[-1]
    step = np.abs(walker.vertices[1] - first).max()
    assert np.abs(last - first).max() <= 1.5 * step, "the last keyframe leads back to the first"


def test_walker_mirror_image_is_half_a_cycle_later(walker):
    half = walker.keyframes // 2
    for k in (0, 5):
        mirrored = walker.vertices[(k + half) % walker.keyframes] * np.array([-1.0, 1.0, 1.0], np.float32)
        sample = walker.vertices[k][::37]
        nearest = np.sqrt(((sample[:, None] - mirrored[None]) ** 2).sum(-1)).min(axis=1)
        assert nearest.max() < 1e-5


def test_walker_variants_differ_and_bad_specs_are_named():
    heights = {name: make_walker(variant=name).bounds()[1, 1] for name in VARIANTS}
    assert heights["tall"] > heights["default"] > heights["stocky"]
    with pytest.raises(InvalidValueError, match="height"):
        WalkerSpec(height=float("nan"))
    with pytest.raises(InvalidValueError, match="keyframes"):
        WalkerSpec(keyframes=1)
    with pytest.raises(InvalidValueError, match="variant"):
        make_walker(variant="giant")


def test_normals_are_unit_and_point_outwards(walker):
    n = walker.normals[0]
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-5)
    head = (walker.region == 0) & (walker.vertices[0, :, 1] > 1.6)
    centre = walker.vertices[0][head].mean(axis=0)
    assert ((walker.vertices[0][head] - centre) * n[head]).sum(axis=1).mean() > 0


def test_degenerate_faces_get_a_defined_normal():
    v = np.array([[[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]]], np.float32)
    n = vertex_normals(v, np.array([[0, 1, 2]]))
    assert np.isfinite(n).all() and np.allclose(n[0, 3], (0, 1, 0))


def test_model_validation_names_the_problem():
    v = np.zeros((2, 3, 3), np.float32)
    f = np.array([[0, 1, 2]])
    ok = dict(albedo=np.ones((3, 3)), region=np.zeros(3))
    with pytest.raises(InvalidValueError, match="face indices"):
        CharacterModel(v, np.array([[0, 1, 5]]), **ok)
    with pytest.raises(InvalidValueError, match="NaN"):
        CharacterModel(np.full((1, 3, 3), np.nan), f, **ok)
    with pytest.raises(InvalidValueError, match="albedo"):
        CharacterModel(v, f, np.ones((2, 3)), np.zeros(3))
    with pytest.raises(InvalidValueError, match="region index"):
        CharacterModel(v, f, np.ones((3, 3)), np.full(3, 7), ("a",))


def write_keyframes(folder, count=3, suffix="obj", grow=0.05):
    for k in range(count):
        box = trimesh.creation.box(extents=(0.4, 1.0 + grow * k, 0.3))
        box.export(folder / f"frame_{k:02d}.{suffix}")


@pytest.mark.parametrize("suffix", ["obj", "ply", "glb"])
def test_keyframe_folder_loads_in_name_order_and_normalises(tmp_path, suffix):
    write_keyframes(tmp_path, 3, suffix)
    model = load_character(tmp_path, height=1.8)
    assert model.keyframes == 3
    tallest = model.vertices[-1, :, 1]
    assert tallest.max() - tallest.min() == pytest.approx(1.8, rel=1e-5), "the tallest keyframe sets the height"
    assert model.vertices[..., 1].min() == pytest.approx(0.0, abs=1e-6), "the lowest point of the cycle is y = 0"
    spans = model.vertices[..., 1].max(axis=1)
    assert spans[0] < spans[1] < spans[2], "keyframes keep the file-name order"


def test_materials_become_regions_and_colours_become_albedo(tmp_path):
    for k in range(2):
        scene = trimesh.Scene()
        body = trimesh.creation.box(extents=(0.5, 1.0, 0.3))
        body.visual.vertex_colors = [200, 0, 0, 255]
        head = trimesh.creation.icosphere(radius=0.2)
        head.apply_translation([0, 0.8 + 0.01 * k, 0])
        head.visual.vertex_colors = [0, 0, 255, 255]
        scene.add_geometry(body, geom_name="body")
        scene.add_geometry(head, geom_name="head")
        scene.export(tmp_path / f"k{k}.glb")
    model = load_character(tmp_path, height=None)
    assert len(model.region_names) == 2 and set(model.region_names) == {"body", "head"}
    for r, name in enumerate(model.region_names):
        colour = model.albedo[model.region == r].mean(axis=0)
        assert np.argmax(colour) == (0 if name == "body" else 2)


def test_inconsistent_keyframes_are_rejected_by_name(tmp_path):
    write_keyframes(tmp_path, 2)
    trimesh.creation.icosphere().export(tmp_path / "frame_99.obj")
    with pytest.raises(InvalidValueError, match="frame_99.obj.*share one topology"):
        load_character(tmp_path)


def test_empty_unreadable_and_missing_inputs(tmp_path):
    with pytest.raises(InvalidValueError, match="no mesh files"):
        load_character(tmp_path)
    (tmp_path / "broken.ply").write_bytes(b"ply\nformat nonsense\n\x00\x01")
    with pytest.raises(InvalidValueError, match="broken.ply"):
        load_character(tmp_path)
    with pytest.raises(InvalidValueError, match="does not exist"):
        load_character(tmp_path / "nope")
    (tmp_path / "bad.npz").write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(InvalidValueError, match="cannot read"):
        load_character(tmp_path / "bad.npz")


def test_npz_with_face_regions_texture_and_z_up(tmp_path):
    base = trimesh.creation.box(extents=(0.4, 0.3, 1.6))  # tall along z
    frames = np.stack([base.vertices, base.vertices * 1.01])
    face_region = (np.arange(len(base.faces)) % 2).astype(np.int32)
    texture = np.zeros((2, 2, 3), np.uint8)
    texture[1] = (0, 255, 0)  # bottom row (v = 0) green, top row black
    uv = np.zeros((len(base.vertices), 2))
    path = tmp_path / "char.npz"
    np.savez(path, vertices=frames, faces=base.faces, region=face_region, uv=uv, texture=texture,
             region_names=np.array(["left", "right"]), cycle_length=0.5)
    model = load_character(path, up_axis="z", height=1.6)
    assert model.vertices.shape[1] == 3 * len(base.faces), "per-face regions split the vertices"
    assert model.region_names == ("left", "right")
    tallest = model.vertices[1, :, 1]
    assert tallest.max() - tallest.min() == pytest.approx(1.6, rel=1e-5), "z became up; the tallest frame is 1.6 m"
    assert np.allclose(model.albedo, (0, 1, 0))
    assert model.cycle_length == pytest.approx(0.5 / 1.01), "the cycle scales with the model"


def test_npz_missing_arrays_and_bad_shapes(tmp_path):
    np.savez(tmp_path / "a.npz", vertices=np.zeros((1, 3, 3)))
    with pytest.raises(InvalidValueError, match="faces"):
        load_character(tmp_path / "a.npz")
    np.savez(tmp_path / "b.npz", vertices=np.zeros((1, 3, 2)), faces=np.array([[0, 1, 2]]))
    with pytest.raises(InvalidValueError, match="vertices must be"):
        load_character(tmp_path / "b.npz")
    np.savez(tmp_path / "c.npz", vertices=np.zeros((1, 3, 3)), faces=np.array([[0, 1, 2]]))
    with pytest.raises(InvalidValueError, match="flat"):
        load_character(tmp_path / "c.npz")
    with pytest.raises(InvalidValueError, match="up_axis"):
        load_character(tmp_path / "c.npz", up_axis="w")
