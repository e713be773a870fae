"""Baking impostors (headless GL): exact reproduction, planes, packing, mirroring, groups."""

from __future__ import annotations

import numpy as np
import pytest

from engine import InvalidValueError
from engine.character.gpu import MeshRenderer, gbuffer
from engine.character.procedural import WalkerSpec, make_walker
from engine.gl import headless_context, read_depth, read_rgba8
from engine.impostor.accuracy import AccuracyRenderer, ViewCamera
from engine.impostor.baker import BakeParams, bake, bake_camera, fit_quad, visible_points
from engine.impostor.layouts import LatLongLayout, OctahedralLayout
from engine.impostor.packing import overlaps, pack_shelves
from engine.impostor.plane import fit_plane, reprojection_error


@pytest.fixture(scope="module")
def walker():
    return make_walker(WalkerSpec(detail=16, keyframes=8))


@pytest.fixture(scope="module")
def baked(walker):
    return bake(walker, LatLongLayout(16, 4), BakeParams(image_size=96, keyframes=4), progress=False)


def test_impostor_from_its_sampling_view_reproduces_the_polygons(walker, baked):
    acc = AccuracyRenderer(walker, baked)
    try:
        layout = baked.layout
        for view in (0, 5, 13, 21, 40, 63):  # horizon, rings, the pole ring
            for keyframe in (0, 3):
                camera = ViewCamera.like_bake(baked, layout.decode([view])[0])
                record = baked.record(keyframe, int(layout.encode(camera.direction)[0]))
                value, similarity = acc.compare(keyframe, camera, record)
                assert value >= 40.0, f"view {view} keyframe {keyframe}: {value:.1f} dB"
                assert similarity > 0.99
    finally:
        acc.release()


def test_records_are_complete_and_finite(baked):
    assert baked.count == 4 * 64
    assert (baked.page >= 0).all()
    assert np.isfinite(baked.corners).all() and np.isfinite(baked.uv).all()
    np.testing.assert_allclose(np.linalg.norm(baked.normal, axis=1), 1.0, atol=1e-5)
    assert ((baked.uv >= 0) & (baked.uv <= 1)).all()
    # the displaced plane faces the sampling direction and sits within the template's sphere
    directions = np.tile(baked.layout.decode(np.arange(64)), (4, 1))
    np.testing.assert_allclose(baked.normal, directions, atol=1e-6)
    assert (np.abs(baked.plane_depth) < baked.radius).all()


def test_quads_are_rectangles_on_their_plane(baked):
    c = baked.corners.astype(np.float64)
    d01, d03 = c[:, 1] - c[:, 0], c[:, 3] - c[:, 0]
    np.testing.assert_allclose(c[:, 2], c[:, 1] + d03, atol=1e-4)
    cos = np.einsum("ij,ij->i", d01, d03) / np.linalg.norm(d01, axis=1) / np.linalg.norm(d03, axis=1)
    assert np.abs(cos).max() < 1e-3
    assert np.abs(np.einsum("ij,ij->i", d01, baked.normal)).max() < 1e-4


def test_pages_hold_each_crop_with_empty_gutters(baked):
    sizes = baked.rect[:, 2:]
    stored = np.unique(baked.source)
    assert not overlaps_of(baked, stored)
    for r in stored[::9]:
        page = baked.albedo_pages[baked.page[r]]
        x, y, w, h = baked.rect[r]
        ring = np.ones((h + 2, w + 2), bool)
        ring[1:-1, 1:-1] = False
        window = page[y - 1:y + h + 1, x - 1:x + w + 1, 3]
        assert window.shape == ring.shape, "gutter inside the page"
        assert (window[ring] == 0).all(), "gutter pixels are empty"
        assert page[y:y + h, x:x + w, 3].any(axis=0)[[0, -1]].all(), "crop is tight left and right"
        assert page[y:y + h, x:x + w, 3].any(axis=1)[[0, -1]].all(), "crop is tight top and bottom"
    assert (sizes[stored] <= 96).all()


def overlaps_of(db, stored):
    from engine.impostor.packing import Packing

    packing = Packing(db.page[stored].astype(np.int32), db.rect[stored, 0], db.rect[stored, 1],
                      db.albedo_pages[0].shape[1], [p.shape[0] for p in db.albedo_pages])
    return overlaps(packing, db.rect[stored, 2:])


def test_tight_packing_beats_the_grid(baked):
    assert baked.tight_bytes <= 0.45 * baked.grid_bytes


def test_texture_group_zero_comes_first(baked):
    groups = baked.group_pages()
    assert len(groups) == baked.layout.lod_levels
    assert groups[0] == [0]


def test_packer_random_rectangles_never_overlap():
    rng = np.random.default_rng(4)
    for _ in range(5):
        sizes = rng.integers(1, 120, size=(300, 2))
        packing = pack_shelves(sizes, page_size=512, gutter=1)
        assert not overlaps(packing, sizes)
        heights = np.array(packing.heights)[packing.page]
        assert (packing.x - 1 >= 0).all() and (packing.y - 1 >= 0).all()
        assert (packing.x + sizes[:, 0] + 1 <= packing.width).all()
        assert (packing.y + sizes[:, 1] + 1 <= heights).all()
    with pytest.raises(InvalidValueError, match="exceeds"):
        pack_shelves([[600, 10]], page_size=512)
    with pytest.raises(InvalidValueError, match="at least 1"):
        pack_shelves([[0, 10]], page_size=512)
    assert pack_shelves(np.zeros((0, 2)), 512).heights == [0]


def test_aligned_slots_keep_every_compression_block_to_one_sample():
    rng = np.random.default_rng(8)
    sizes = rng.integers(1, 90, size=(200, 2))
    packing = pack_shelves(sizes, page_size=512, gutter=1, align=4)
    assert not overlaps(packing, sizes)
    owner = {}
    for i, (w, h) in enumerate(sizes):  # which sample each 4 x 4 block of its rectangle touches
        x, y, p = int(packing.x[i]), int(packing.y[i]), int(packing.page[i])
        for bx in range(x // 4, (x + w - 1) // 4 + 1):
            for by in range(y // 4, (y + h - 1) // 4 + 1):
                assert owner.setdefault((p, bx, by), i) == i, "a block shared by two samples"
    assert packing.width % 4 == 0 and all(h % 4 == 0 for h in packing.heights)
    with pytest.raises(InvalidValueError, match="multiple of align"):
        pack_shelves(sizes, page_size=514, align=4)


def test_the_bake_and_its_levels_align_their_slots_to_blocks(walker):
    from engine.impostor.lod import build_levels

    db = bake(walker, LatLongLayout(8, 2), BakeParams(image_size=30, distance=20.0), progress=False)
    for uv_source, pages in ((db, db.albedo_pages), *((level, level.albedo_pages) for level in build_levels(db, 2))):
        drawn = np.flatnonzero(uv_source.page >= 0)
        owner = {}
        for r in drawn:
            page = pages[uv_source.page[r]]
            h, w = page.shape[:2]
            u0, v0, u1, v1 = uv_source.uv[r]
            x0, x1 = sorted((round(u0 * w), round(u1 * w)))
            y0, y1 = sorted((round(v0 * h), round(v1 * h)))
            for bx in range(x0 // 4, (x1 - 1) // 4 + 1):
                for by in range(y0 // 4, (y1 - 1) // 4 + 1):
                    key = (int(uv_source.page[r]), bx, by)
                    assert owner.setdefault(key, int(r)) == int(r), "no compression block holds two samples"
    with pytest.raises(InvalidValueError, match="multiple of 4"):
        BakeParams(image_size=30, page_size=1022)


def render_sample(walker, keyframe, direction, up, size=96, distance=20.0):
    ctx = headless_context()
    mesh = MeshRenderer(ctx, walker)
    fbo = gbuffer(ctx, size, size)
    try:
        fbo.use()
        ctx.viewport = (0, 0, size, size)
        ctx.enable(ctx.DEPTH_TEST)
        fbo.clear(0, 0, 0, 0, depth=1.0)
        cam = bake_camera(mesh.centre, mesh.radius, direction, up, distance, size)
        mesh.draw(keyframe, cam.view_proj, cam.towards_eye)
        return cam, read_rgba8(fbo, 0).copy(), read_depth(fbo).copy()
    finally:
        fbo.release()
        mesh.release()


def test_displaced_plane_has_less_reprojection_error_than_origin_plane(walker):
    layout = LatLongLayout(16, 4)
    rng = np.random.default_rng(11)
    errors = {"displaced": [], "origin": [], "pca": []}
    for view in rng.choice(layout.count - 16, 10, replace=False):
        direction = layout.decode([view])[0]
        cam, albedo, depth = render_sample(walker, int(rng.integers(8)), direction, layout.camera_up([view])[0])
        points = visible_points(cam, depth, albedo[..., 3] > 0)
        for offset in rng.normal(size=(4, 3)) * 0.2:  # off-sample views about 10 degrees away
            other = direction + offset
            other[1] = abs(other[1])
            other /= np.linalg.norm(other)
            view_cam = bake_camera(cam.eye - 20.0 * direction, 1.0, other, np.array([0.0, 1.0, 0.0]), 20.0, 96)
            for kind in errors:
                point, normal = fit_plane(points, direction, kind)
                errors[kind].append(reprojection_error(points, cam.eye, point, normal, view_cam.view_proj, 96))
    mean = {k: float(np.mean(v)) for k, v in errors.items()}
    assert mean["displaced"] < mean["origin"], mean
    assert mean["pca"] <= mean["displaced"] * 1.5, mean  # least squares is close, but tilted


def test_empty_sample_gives_no_quad():
    cam = bake_camera(np.zeros(3), 1.0, np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0]), 10.0, 16)
    assert fit_quad(cam, np.ones((16, 16), np.float32), np.zeros((16, 16), bool), "displaced") is None


def test_unknown_plane_and_bad_params():
    with pytest.raises(InvalidValueError, match="plane"):
        BakeParams(plane="tilted")
    with pytest.raises(InvalidValueError, match="image_size"):
        BakeParams(image_size=4)
    with pytest.raises(InvalidValueError, match="distance"):
        BakeParams(distance=float("inf"))
    with pytest.raises(InvalidValueError, match="exceed the template radius"):
        bake_camera(np.zeros(3), 1.0, np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0]), 1.0, 16)


@pytest.mark.parametrize("layout", [LatLongLayout(16, 4), OctahedralLayout(8)], ids=repr)
def test_mirrored_records_show_the_mirror_image(walker, layout):
    db = bake(walker, layout, BakeParams(image_size=96, keyframes=4, mirror=True), progress=False)
    assert db.info["stored"] <= 0.6 * db.count and db.mirrored.any()
    acc = AccuracyRenderer(walker, db)
    try:
        values = []
        for record in np.flatnonzero(db.mirrored)[::5]:
            keyframe, view = divmod(int(record), layout.count)
            direction = layout.decode([view])[0]
            if direction[1] > 0.99:
                continue  # at the pole every record differs from the camera by a roll: resampling, not mirroring
            values.append(acc.compare(keyframe, ViewCamera.like_bake(db, direction), int(record))[0])
        # not the 80+ dB of a record from its own view: the mirrored triangles cover the mirrored pixels up to
        # the rasteriser's tie rule at edges (a few silhouette pixels: 3 in the worst record of this walker)
        assert np.median(values) >= 35.0 and min(values) >= 28.0, values
    finally:
        acc.release()


def test_mirroring_needs_even_keyframes(walker):
    with pytest.raises(InvalidValueError, match="even number of keyframes"):
        bake(walker, LatLongLayout(8, 2), BakeParams(image_size=32, keyframes=3, mirror=True), progress=False)


@pytest.mark.parametrize("plane", ["pca", "origin"])
def test_every_plane_reproduces_the_polygons_from_its_own_view(walker, plane):
    """From a sample's own view every plane must match the bake (a bookkeeping check, not accuracy).

    Tilted PCA quads need the projective uv: with the corner depths set to 1 (affine uv) this test fails.
    """
    db = bake(walker, LatLongLayout(16, 4), BakeParams(image_size=96, keyframes=2, plane=plane), progress=False)
    tilt = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", db.normal,
                                                  db.layout.decode(np.arange(db.count) % db.layout.count)), -1, 1)))
    acc = AccuracyRenderer(walker, db)
    try:
        values = []
        for view in (0, 5, 13, 21, 40, 63):
            camera = ViewCamera.like_bake(db, db.layout.decode([view])[0])  # its roll is the encoded sample's
            values.append(acc.compare(0, camera, db.record(0, int(db.layout.encode(camera.direction)[0])))[0])
    finally:
        acc.release()
    if plane == "pca":
        assert tilt.max() > 20.0, "the PCA planes are tilted (the case the projective mapping exists for)"
    assert min(values) >= 40.0, values


def test_the_origin_plane_passes_through_the_template_centre(walker):
    db = bake(walker, LatLongLayout(16, 4), BakeParams(image_size=64, keyframes=2, plane="origin"), progress=False)
    assert np.abs(db.plane_depth[db.page >= 0]).max() < 1e-6, "signed distance of each plane from the centre"
    assert db.centre[1] > 0.5, "the centre is at mid-height, not at the feet"


def test_the_default_bake_maps_one_texel_to_one_pixel_at_the_activation_distance():
    from engine.impostor.baker import bake_for_activation

    params = bake_for_activation(12.0, 1.0)
    assert (params.image_size, params.distance) == (138, 12.0)
    focal = 768 / (2 * np.tan(np.radians(50.0) / 2))
    covered = focal * 2 * np.tan(np.arcsin(1.0 / 12.0))  # pixels the sphere spans on the reference screen
    assert abs(params.image_size - covered) <= 0.5
    assert bake_for_activation(0.5, 1.0).distance == pytest.approx(1.05), "never inside the bounding sphere"
    with pytest.raises(InvalidValueError):
        bake_for_activation(float("nan"), 1.0)
