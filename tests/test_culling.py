"""Occlusion culling: the kd-tree, the horizon against brute force, Hi-Z, and zero false culls against id buffers."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import shapely

from engine.city.heightmap import clearance, geometry_heightmap, rasterise_footprints, render_heightmap
from engine.city.model import City, load_city
from engine.city.occluders import MIN_OCCLUDER, build_occluder_tree
from engine.city.procedural import make_city
from engine.errors import InvalidValueError
from engine.render.view import Camera
from engine.world import World
from game.camera_paths import CameraGuide, StreetWalk, path_point
from systems.culling import CullingPlugin, CullingSettings, CullingStats
from systems.culling import kernels
from systems.culling.accuracy import CullingProbe
from systems.culling.hiz import pyramid, reduce_max
from systems.culling.probes import KINDS, probe_cameras
from systems.culling.reference import visible_agents
from systems.culling.system import Horizon
from systems.impostor_select.kernels import OCCLUDED
from systems.navigation import NavigationPlugin
from systems.rendering import RenderPlugin, main_view

RADIUS, TOP = 1.9, 2.8  # the default walker's cylinder grown by one radius (reach 1), as the system uses it


def horizon_hidden(city: City, eye, position, tile: float = 2.0, bins: int = 4096, excluded=(), fovy=60.0,
                   target=None) -> np.ndarray:
    """The 2.5D culler's flags for agents at ``position`` seen from ``eye`` (a camera looking at ``target``)."""
    tree = build_occluder_tree(city, tile=tile)
    horizon = Horizon(tree, bins)
    eye = np.asarray(eye, np.float64)
    camera = Camera(eye=eye, target=eye + [1.0, 0.0, 0.0] if target is None else target, fovy=math.radians(fovy))
    camera.frustum_planes_rel = lambda: np.zeros((6, 4))  # every plane passes: test occlusion alone
    hidden = np.zeros(len(position), np.uint8)
    horizon.cull(np.asarray(position, np.float32), camera, TOP, RADIUS, list(excluded), hidden)
    return hidden.astype(bool)


def rect(x0, z0, x1, z1):
    return np.array([[x0, z0], [x1, z0], [x1, z1], [x0, z1]], np.float64)


def terraced_city(offset=(0.0, 0.0)) -> City:
    """Rows of touching buildings (terraced blocks) of mixed heights, a low garden wall and an L-shaped block."""
    ox, oz = offset
    rings, heights = [], []
    for row in range(3):
        z0 = -40 + row * 30
        x = -45.0
        for k in range(7):
            w = 6.0 + (k * 37 % 5)
            rings.append(rect(ox + x, oz + z0, ox + x + w, oz + z0 + 12))
            heights.append(8.0 + (k * 13 + row * 7) % 9)
            x += w  # touching: each starts where the last ended
    rings.append(rect(ox + 10, oz + 40, ox + 30, oz + 40.4))  # a 1.1 m garden wall
    heights.append(1.1)
    rings.append(np.array([[30, -40], [45, -40], [45, -10], [38, -10], [38, -30], [30, -30]], np.float64)
                 + [ox, oz])
    heights.append(12.0)
    return City(rings, heights, [ox - 60, oz - 60, ox + 60, oz + 60])


# -- the kd-tree ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("city_kind", ["procedural", "terraced"])
def test_the_tree_partitions_the_tiles_and_its_occluders_stay_inside_the_prisms(city_kind):
    city = make_city(seed=3) if city_kind == "procedural" else terraced_city()
    tree = build_occluder_tree(city)
    leaves = np.flatnonzero(tree.child[:, 0] < 0)
    covered = np.zeros(tree.tiles.shape, int)
    for leaf in leaves:
        i0, i1, j0, j1 = tree.box[leaf]
        covered[i0:i1, j0:j1] += 1
        assert (tree.tiles[i0:i1, j0:j1] == leaf).all(), "each tile points to the leaf holding it"
    assert (covered == 1).all(), "the leaves partition the tiles"
    for node in np.flatnonzero(tree.child[:, 0] >= 0):
        a, b = tree.child[node]
        assert a > node and b > node, "parents are stored before children"
        assert tree.top[node] >= max(tree.top[a], tree.top[b]) - 1e-6
    rects = tree.leaf_rects()
    polygons = [shapely.Polygon(r) for r in city.footprints]
    solid = tree.occluders()
    assert len(solid) > 10
    seams = 0
    for leaf in solid:
        owners = [f for f in tree.owner[leaf] if f >= 0]
        seams += len(owners) == 2
        union = shapely.union_all([polygons[f] for f in owners])
        assert union.covers(shapely.box(*rects[leaf])), "an occluder never leaves its footprints"
        assert MIN_OCCLUDER <= tree.height[leaf] <= min(city.heights[f] for f in owners)
    assert seams > 0, "touching buildings make solid seams"


def test_mesh_city_occluders_come_from_the_eroded_heightmap_and_stay_inside_the_geometry(tmp_path):
    source = terraced_city()
    mesh = source.mesh()
    mesh.export(tmp_path / "terraced.obj")
    city = load_city(tmp_path / "terraced.obj")
    assert not city.footprints
    hm = render_heightmap(city, 0.5)
    tree = build_occluder_tree(city, hm)
    solid = tree.occluders()
    assert len(solid) > 10
    rng = np.random.default_rng(0)
    offset = city.origin[[0, 2]]  # the loader recentres the mesh: footprints in its local frame
    polygons = [shapely.Polygon(r - offset) for r in source.footprints]
    for leaf in solid:
        x0, z0, x1, z1 = tree.leaf_rects()[leaf]
        for x, z in zip(rng.uniform(x0, x1, 8), rng.uniform(z0, z1, 8)):
            tops = [h for p, h in zip(polygons, source.heights) if p.covers(shapely.Point(x, z))]
            assert tops and max(tops) >= tree.height[leaf] - 1e-3, "every occluder point is solid up to its height"


def test_bad_tree_and_settings_input_is_refused():
    with pytest.raises(InvalidValueError, match="tile"):
        build_occluder_tree(make_city(seed=0), tile=0.0)
    with pytest.raises(InvalidValueError, match="method"):
        CullingSettings(method="bsp")
    with pytest.raises(InvalidValueError, match="bins"):
        CullingSettings(bins=100)
    with pytest.raises(InvalidValueError, match="reach"):
        CullingSettings(reach=-1.0)


# -- the horizon against brute force ---------------------------------------------------------------------
def test_occluder_claims_hold_for_every_ray_of_the_bin():
    """The (slope, from distance) an occluder claims for an azimuth range, against many exact rays: the distance
    bounds every ray's entry (roof above the eye) or exit (below), and the slope is within every ray's."""
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(400):
        x0, z0 = rng.uniform(-40, 40, 2)
        x1, z1 = x0 + rng.uniform(0.5, 20), z0 + rng.uniform(0.5, 20)
        if x0 <= 0 <= x1 and z0 <= 0 <= z1:
            continue
        lo, hi = kernels.rect_span(x0, z0, x1, z1)
        a = rng.uniform(lo, hi)
        b = min(hi, a + rng.uniform(1e-4, 0.3))
        h, ey = rng.uniform(1, 30), rng.choice([1.7, 15.0, 40.0])
        s, d = kernels.occluder_value(x0, z0, x1, z1, h, ey, a, b)
        if s == -np.inf:
            continue
        for theta in np.linspace(a, b, 64):
            enter, leave = kernels.entry_exit(x0, z0, x1, z1, theta)
            where = enter if h >= ey else leave  # the point on the ray giving the highest slope over the prism
            assert d >= where - 1e-9, (x0, z0, x1, z1, h, ey, a, b)
            assert s <= (h - ey) / where + 1e-12
        checked += 1
    assert checked > 300


@pytest.mark.parametrize("seed", range(4))
def test_the_horizon_never_hides_an_agent_brute_force_sees_and_hides_most_it_cannot(seed):
    rng = np.random.default_rng(seed)
    city = terraced_city()
    tree = build_occluder_tree(city)
    hm = rasterise_footprints(city)
    open_cells = np.argwhere(hm.heights == 0)
    xs, zs = hm.centres()
    picks = open_cells[rng.integers(0, len(open_cells), 80)]
    position = np.stack([xs[picks[:, 1]], np.zeros(len(picks)), zs[picks[:, 0]]], axis=1)
    hidden_total, truth_total = 0, 0
    for eye_y in (1.7, 6.0, 25.0):
        i, j = open_cells[rng.integers(len(open_cells))]
        eye = np.array([xs[j], eye_y, zs[i]])
        hidden = horizon_hidden(city, eye, position)
        seen = visible_agents(eye, position, RADIUS, TOP, city.footprints, city.heights)
        assert not (hidden & seen).any(), f"eye {eye}: hid agents {np.flatnonzero(hidden & seen)} that rays reach"
        hidden_total += int(hidden.sum())
        truth_total += int((~seen).sum())
    assert tree.nodes > 0
    if truth_total:
        assert hidden_total >= 0.5 * truth_total, (hidden_total, truth_total)


def test_touching_buildings_hide_together_what_neither_hides_alone():
    """Occluder fusion: a 12 m wall split into two touching buildings at a tile's middle hides the agent behind the
    seam; one building alone does not."""
    left, right = rect(-10.0, 5.0, 1.0, 9.0), rect(1.0, 5.0, 12.0, 9.0)  # the seam at x = 1, inside a 2 m tile
    both = City([left, right], [12.0, 12.0], [-40, -40, 40, 40])
    alone = City([left], [12.0], [-40, -40, 40, 40])
    eye, agent = [1.0, 1.7, -10.0], np.array([[1.0, 0.0, 25.0]])
    assert horizon_hidden(both, eye, agent, target=np.array([1.0, 1.7, 10.0]))[0]
    assert not horizon_hidden(alone, eye, agent, target=np.array([1.0, 1.7, 10.0]))[0]
    assert visible_agents(np.array(eye), agent, RADIUS, TOP, alone.footprints, alone.heights)[0]


def test_an_agent_taller_than_a_low_wall_is_never_hidden_by_it():
    wall = City([rect(-10.0, 4.8, 10.0, 5.2)], [1.1], [-40, -40, 40, 40])
    agent = np.array([[0.0, 0.0, 6.5]])  # right behind the wall
    for eye in ([0.0, 1.7, -10.0], [0.0, 0.5, -3.0]):
        assert not horizon_hidden(wall, eye, agent)[0]


def test_eye_inside_a_footprint_or_on_its_edge_has_defined_behaviour():
    city = City([rect(-5.0, -5.0, 5.0, 5.0), rect(-20.0, 10.0, 20.0, 14.0)], [10.0, 10.0], [-40, -40, 40, 40])
    tree = build_occluder_tree(city)
    behind = np.array([[0.0, 0.0, 25.0], [30.0, 0.0, 0.0]])
    inside = [0.0, 1.7, 0.0]
    assert tree.owners_holding(np.array(inside)) == [0]
    assert tree.owners_holding(np.array([0.0, 12.0, 0.0])) == [], "on the roof: not inside"
    hidden = horizon_hidden(city, inside, behind, excluded=tree.owners_holding(np.array(inside)))
    assert not hidden[1], "the building the eye is in occludes nothing"
    assert hidden[0], "the other building still occludes what is behind it"
    edge = [5.0, 1.7, 0.0]  # exactly on the first footprint's edge
    hidden = horizon_hidden(city, edge, behind, excluded=tree.owners_holding(np.array(edge)))
    seen = visible_agents(np.array(edge), behind, RADIUS, TOP, city.footprints, city.heights)
    assert not (hidden & seen).any()


def test_degenerate_inputs_are_safe():
    city = City([], [], [-50, -50, 50, 50])
    assert build_occluder_tree(city).occluders().size == 0
    assert not horizon_hidden(city, [0, 1.7, 0], np.array([[10.0, 0.0, 0.0]])).any(), "an empty city hides nothing"
    city = terraced_city()
    assert horizon_hidden(city, [0, 1.7, -55], np.zeros((0, 3))).size == 0, "no agents"
    odd = np.array([[np.nan, 0.0, 0.0], [1e9, 0.0, 0.0], [-1e9, 0.0, 3.0], [np.inf, 0.0, 0.0]])
    assert not horizon_hidden(city, [0, 1.7, -55], odd).any(), "off the tiles or NaN: never hidden, never indexed"


def test_a_million_agents_are_flagged_in_one_call():
    city = make_city(seed=0)
    rng = np.random.default_rng(1)
    n = 1_000_000
    position = np.zeros((n, 3), np.float32)
    position[:, 0], position[:, 2] = rng.uniform(-120, 120, n), rng.uniform(-120, 120, n)
    hidden = horizon_hidden(city, [0.0, 1.7, -110.0], position, target=np.array([0.0, 1.7, 0.0]))
    assert 0.3 * n < hidden.sum() < n


def test_far_from_the_origin_the_flags_are_the_same():
    """A GeoJSON-like city 500 km out, recentred by the loader's origin: the same flags as at the origin."""
    near, far = terraced_city(), terraced_city(offset=(5e5, -3e5))
    rng = np.random.default_rng(2)
    position = np.stack([rng.uniform(-55, 55, 400), np.zeros(400), rng.uniform(-55, 55, 400)], axis=1)
    eye = np.array([-50.0, 1.7, -50.0])
    a = horizon_hidden(near, eye, position)
    b = horizon_hidden(far, eye + [5e5, 0, -3e5], (position + [5e5, 0, -3e5]).astype(np.float32))
    assert a.sum() > 50
    assert (a != b).mean() < 0.01  # float32 positions 500 km out are rounded to 3 cm


# -- Hi-Z -------------------------------------------------------------------------------------------------
def test_the_max_pyramid_matches_numpy():
    rng = np.random.default_rng(0)
    for shape in ((1, 1), (5, 3), (64, 48), (37, 100)):
        depth = rng.random(shape).astype(np.float32)
        levels = pyramid(depth)
        assert levels[-1].shape == (1, 1) and levels[-1][0, 0] == depth.max()
        for a, b in zip(levels, levels[1:]):
            padded = np.pad(a, ((0, a.shape[0] % 2), (0, a.shape[1] % 2)), constant_values=-np.inf)
            ref = padded.reshape(padded.shape[0] // 2, 2, padded.shape[1] // 2, 2).max(axis=(1, 3))
            assert np.array_equal(b, ref)
    out = np.zeros((1, 1), np.float32)
    reduce_max(np.array([[0.25]], np.float32), out)
    assert out[0, 0] == np.float32(0.25)


# -- against the id buffer --------------------------------------------------------------------------------
def geojson_city(tmp_path) -> City:
    """Terraced blocks written as GeoJSON 500 km from its coordinates' origin, loaded back."""
    city = terraced_city(offset=(5e5, 3e5))
    features = [{"type": "Feature", "properties": {"height": float(h)},
                 "geometry": {"type": "Polygon", "coordinates": [[list(map(float, p)) for p in ring]
                                                                 + [list(map(float, ring[0]))]]}}
                for ring, h in zip(city.footprints, city.heights)]
    path = tmp_path / "terraced.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "features": features}))
    return load_city(path)


@pytest.fixture(scope="module")
def procedural_probe():
    with CullingProbe(make_city(seed=0), 2000, width=256, height=192) as probe:
        yield probe


@pytest.mark.parametrize("kind", KINDS)
def test_no_false_culls_in_the_procedural_city(procedural_probe, kind):
    p = procedural_probe
    cams = probe_cameras(kind, 200, p.heightmap, p.cull.resource(City).bounds, seed=11, width=256, height=192)
    tally = p.measure(cams, ("2.5d",))["2.5d"]
    assert tally.false_culls == 0, tally.worst
    assert tally.occluded > 0
    if kind == "street":
        assert tally.culled_frac >= 0.70, f"street level: {tally.culled_frac:.1%} of frustum-visible agents culled"


@pytest.mark.parametrize("kind", KINDS)
def test_no_false_culls_in_a_geojson_city(tmp_path, kind):
    city = geojson_city(tmp_path)
    with CullingProbe(city, 600, width=256, height=192) as p:
        cams = probe_cameras(kind, 200, p.heightmap, city.bounds, seed=12, width=256, height=192)
        tally = p.measure(cams, ("2.5d",))["2.5d"]
    assert tally.false_culls == 0, tally.worst
    assert tally.occluded > 0


def test_hiz_has_no_false_culls_and_culls(procedural_probe):
    p = procedural_probe
    bounds = p.cull.resource(City).bounds
    cams = [c for kind in KINDS for c in probe_cameras(kind, 30, p.heightmap, bounds, seed=13, width=256,
                                                       height=192)]
    tally = p.measure(cams, ("hiz",))["hiz"]
    assert tally.false_culls == 0, tally.worst
    assert tally.culled_frac > 0.3


def test_special_views_have_no_false_culls(procedural_probe):
    """Along a street axis, straight down, inside a building, on a footprint edge, and teleported between frames."""
    p = procedural_probe
    city = p.cull.resource(City)
    hm = p.heightmap
    room = clearance(hm, 0.4)
    xs, zs = hm.centres()
    i, j = np.unravel_index(np.argmax(np.where(np.isfinite(room), room, 0)), room.shape)
    street = np.array([xs[j], 1.7, zs[i]])
    ring, h = city.footprints[5], city.heights[5]
    inside = np.array([*ring.mean(axis=0), 0.0])[[0, 2, 1]] + [0.0, 1.7, 0.0]
    edge = np.array([ring[0, 0], 1.7, 0.5 * (ring[0, 1] + ring[3, 1])])
    cams = [Camera(eye=street, target=street + [50.0, 0.0, 0.0]), Camera(eye=street, target=street + [0, 0, 50.0]),
            Camera(eye=street + [0, 80, 0], target=street + [0, 0, 0.01]),  # straight down, nearly
            Camera(eye=inside, target=inside + [10.0, 0.0, 3.0]), Camera(eye=edge, target=edge + [10.0, 0.0, 0.0]),
            Camera(eye=edge, target=edge - [10.0, 0.0, 0.0]), Camera(eye=street, target=street - [50.0, 0.0, 0.0])]
    for cam in cams:
        cam.width, cam.height = 256, 192
    tally = p.measure(cams, ("2.5d", "hiz"))
    for method, t in tally.items():
        assert t.false_culls == 0, (method, t.worst)
    assert tally["2.5d"].occluded > 0


def test_the_selection_counts_occluded_apart_and_fake_shadows_keep_them(procedural_probe):
    p = procedural_probe
    cam = probe_cameras("street", 1, p.heightmap, p.cull.resource(City).bounds, seed=5, width=256, height=192)[0]
    view = main_view(p.cull)
    view.camera.eye, view.camera.target = cam.eye, cam.target
    p.settings.method = "2.5d"
    p.cull.step(0.0)
    d = view.draw
    n = p.cull.agents.count
    kind = d.kind[:n]
    assert d.occluded == int((kind == OCCLUDED).sum()) > 0
    assert d.frustum_culled + d.occluded + d.n_impostors + d.n_polygons <= n
    assert d.culling_ms > 0
    p.settings.method = "none"
    p.cull.step(0.0)
    assert view.draw.occluded == 0 and view.draw.hidden.size == 0


def test_a_high_camera_switches_the_culler_off_and_probes_again():
    world = World(seed=0, capacity=500)
    navigation = NavigationPlugin(city=make_city(seed=0))
    world.add_plugin(navigation)
    render = RenderPlugin(width=128, height=96, progress=False)
    world.add_plugin(render)
    settings = CullingSettings(adaptive=True, probe_every=4)
    world.add_plugin(CullingPlugin(settings))
    navigation.spawn(world, 500)
    world.finalize()
    camera = main_view(world).camera
    camera.eye, camera.target = np.array([0.0, 400.0, 1.0]), np.zeros(3)  # far above: nothing is hidden
    skipped = []
    for _ in range(9):
        world.step(0.0)
        skipped.append(world.resource(CullingStats).skipped["main"])
    assert skipped == [False, True, True, True, False, True, True, True, False]
    camera.eye, camera.target = np.array([0.0, 1.7, -100.0]), np.array([0.0, 1.7, 0.0])
    for _ in range(3):  # back among the buildings: culled at once, and every frame
        world.step(0.0)
        assert not world.resource(CullingStats).skipped["main"]


# -- the street walk --------------------------------------------------------------------------------------
def test_the_street_walk_stays_in_the_streets_of_every_kind_of_city(tmp_path):
    from tests.test_render_pipeline import city_cases

    rings = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], np.float64)
    npz = tmp_path / "blocks.npz"
    np.savez(npz, rings=np.concatenate([rings + [x, z] for x in (-30, 0, 30) for z in (-30, 0, 30)]),
             offsets=np.arange(0, 37, 4), heights=np.full(9, 12.0))
    cases = city_cases(tmp_path) + [("npz", load_city(npz))]
    for name, city in cases:
        hm = geometry_heightmap(city, 0.5)
        room = clearance(hm, 0.4)
        guide = CameraGuide(hm)
        walk = guide.street()
        assert walk.length > 50.0, name
        for t in np.linspace(0.0, 1.0, 300, endpoint=False):
            eye, target = path_point("street", t, city.bounds, guide)
            i, j = hm.cell_of(np.array([eye[0]]), np.array([eye[2]]))
            assert room[i[0], j[0]] >= 1.0, (name, t, eye)
            assert abs(eye[1] - 1.7) < 0.5 and np.linalg.norm(target - eye) > 1.0
    with pytest.raises(InvalidValueError, match="street"):
        path_point("street", 0.0, cases[0][1].bounds, None)
    blocked = rasterise_footprints(City([rect(-50, -50, 50, 50)], [10.0], [-50, -50, 50, 50]), 0.5)
    with pytest.raises(InvalidValueError, match="no street"):
        StreetWalk(blocked)
