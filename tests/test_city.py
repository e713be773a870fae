"""Cities and heightmaps: procedural city, loaders, GPU vs CPU heightmap, walkable cells."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from engine import InvalidValueError
from engine.city.heightmap import (
    Heightmap,
    nearest_walkable,
    points_in_polygon,
    rasterise_footprints,
    render_heightmap,
    walkable_mask,
)
from engine.city.model import City, load_city
from engine.city.procedural import PLATFORM_HEIGHT, STEP_HEIGHT, WALL_HEIGHT, make_city


@pytest.fixture(scope="module")
def city():
    return make_city(seed=3)


def test_city_is_deterministic_and_has_every_kind_of_feature(city):
    again = make_city(seed=3)
    assert len(again.footprints) == len(city.footprints)
    assert all(np.array_equal(a, b) for a, b in zip(again.footprints, city.footprints))
    heights = np.round(city.heights, 3)
    assert (heights >= 6).sum() > 20, "buildings"
    for feature in (STEP_HEIGHT, PLATFORM_HEIGHT, WALL_HEIGHT):
        assert (heights == feature).any(), f"a feature {feature} m high"
    other = make_city(seed=4)
    assert len(other.heights) != len(city.heights) or not np.array_equal(other.heights, city.heights)


def test_gpu_heightmap_agrees_with_cpu_rasterisation(city):
    cpu, gpu = rasterise_footprints(city, 0.5), render_heightmap(city, 0.5)
    assert cpu.shape == gpu.shape
    diff = np.abs(cpu.heights - gpu.heights)
    agree = diff < 1e-3
    assert agree.mean() > 0.999
    # disagreements only where a footprint edge passes through a cell centre (a rasteriser tie)
    xs, zs = cpu.centres()
    edges = np.concatenate([f.ravel() for f in city.footprints])
    ii, jj = np.nonzero(~agree)
    on_edge = np.isin(np.round(zs[ii], 6), np.round(edges, 6)) | np.isin(np.round(xs[jj], 6), np.round(edges, 6))
    assert on_edge.all()


def test_walkable_mask_excludes_buildings_and_keeps_platforms(city):
    hm = rasterise_footprints(city, 0.5)
    walk = walkable_mask(hm, 0.5)
    assert not walk[hm.heights > 1.0].any(), "roofs, walls and fountains are not walkable"
    assert walk[np.isclose(hm.heights, PLATFORM_HEIGHT)].mean() > 0.95, "platforms are climbable"
    assert walk[np.isclose(hm.heights, STEP_HEIGHT)].mean() > 0.95
    assert 0.3 < walk.mean() < 0.8


def test_points_in_polygon_even_odd():
    square = np.array([[0, 0], [2, 0], [2, 2], [0, 2]], float)
    x, z = np.array([1.0, 3.0, -0.5, 1.999]), np.array([1.0, 1.0, 1.0, 0.001])
    assert points_in_polygon(x, z, square).tolist() == [True, False, False, True]
    concave = np.array([[0, 0], [4, 0], [4, 4], [2, 1], [0, 4]], float)
    assert points_in_polygon(np.array([2.0, 2.0]), np.array([0.5, 3.0]), concave).tolist() == [True, False]


def test_heightmap_sampling_outside_is_a_wall():
    hm = Heightmap(np.array([[0.0, 1.0], [2.0, 3.0]]), -1.0, -1.0, 1.0)
    assert hm.sample(np.array([-0.5, 0.5, 5.0, np.nan]), np.array([-0.5, 0.5, 0.0, 0.0])).tolist() == [
        0.0, 3.0, np.inf, np.inf]
    with pytest.raises(InvalidValueError, match="cell size"):
        Heightmap(np.zeros((2, 2)), 0, 0, 0.0)


def test_nearest_walkable_moves_only_blocked_points():
    heights = np.zeros((5, 5), np.float32)
    heights[1:4, 1:4] = 10.0
    hm = Heightmap(heights, 0.0, 0.0, 1.0)
    walk = walkable_mask(hm, 0.5)
    moved = nearest_walkable(hm, walk, np.array([2.5, 0.5, 9.0]), np.array([2.5, 0.5, 2.5]))
    i, j = hm.cell_of(moved[:, 0], moved[:, 1])
    assert walk[i, j].all()
    assert moved[1].tolist() == [0.5, 0.5], "a free point stays"
    assert abs(moved[0, 0] - 2.5) + abs(moved[0, 1] - 2.5) <= 2.0 + 1e-9, "moved to a nearest free cell"


def test_geojson_and_npz_footprints_load_recentred(tmp_path):
    far = 100_000.0
    feature = {"type": "Feature", "properties": {"height": 12.5},
               "geometry": {"type": "Polygon", "coordinates": [[[far, far], [far + 10, far], [far + 10, far + 20],
                                                                [far, far + 20], [far, far]]]}}
    (tmp_path / "c.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": [feature]}))
    city = load_city(tmp_path / "c.geojson", margin=5.0)
    assert city.heights.tolist() == [12.5]
    assert np.allclose(city.origin, [far + 5, 0.0, -(far + 10)])
    assert np.abs(city.footprints[0]).max() <= 10.0
    rings = np.array([[0, 0], [4, 0], [4, 4], [0, 4], [10, 10], [12, 10], [11, 13]], float)
    np.savez(tmp_path / "c.npz", rings=rings, offsets=[0, 4, 7], heights=[3.0, 8.0])
    city = load_city(tmp_path / "c.npz")
    assert len(city.footprints) == 2 and city.heights.tolist() == [3.0, 8.0]
    hm = rasterise_footprints(city, 0.5)
    assert np.isclose(hm.heights.max(), 8.0)


def test_city_mesh_loads_and_renders(tmp_path):
    box = trimesh.creation.box(extents=(4, 6, 4))
    box.apply_translation([0, 3, 0])
    ground = trimesh.Trimesh([[-10, 0, -10], [10, 0, -10], [10, 0, 10], [-10, 0, 10]], [[0, 2, 1], [0, 3, 2]])
    trimesh.util.concatenate([box, ground]).export(tmp_path / "town.obj")
    city = load_city(tmp_path / "town.obj")
    hm = render_heightmap(city, 0.5)
    assert np.isclose(hm.heights.max(), 6.0, atol=1e-3)
    assert np.isclose(hm.heights[0, 0], 0.0, atol=1e-3)
    assert (np.isclose(hm.heights, 6.0, atol=1e-3)).sum() == 64  # 4 m x 4 m at 0.5 m cells


def test_bad_city_inputs(tmp_path):
    with pytest.raises(InvalidValueError, match="does not exist"):
        load_city(tmp_path / "none.obj")
    (tmp_path / "bad.geojson").write_text("{not json")
    with pytest.raises(InvalidValueError, match="not GeoJSON"):
        load_city(tmp_path / "bad.geojson")
    feature = {"type": "Feature", "properties": {},
               "geometry": {"type": "Polygon", "coordinates": [[[0, 0], [1, 0], [1, 1], [0, 0]]]}}
    (tmp_path / "noh.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": [feature]}))
    with pytest.raises(InvalidValueError, match="feature 0 has neither 'height' nor 'building:levels'"):
        load_city(tmp_path / "noh.geojson")
    np.savez(tmp_path / "bad.npz", rings=np.zeros((4, 2)), offsets=[0, 2, 4], heights=[1.0, 2.0])
    with pytest.raises(InvalidValueError, match="rings >= 3"):
        load_city(tmp_path / "bad.npz")
    with pytest.raises(InvalidValueError, match="heights must be > 0"):
        City([np.array([[0, 0], [1, 0], [1, 1]])], [-1.0], [0, 0, 5, 5])
    with pytest.raises(InvalidValueError, match="bounds"):
        City([], [], [0, 0, 0, 5])
    with pytest.raises(InvalidValueError, match="size"):
        make_city(size=10.0)
