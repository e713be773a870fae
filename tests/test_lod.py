"""Texture levels: majority downsampling against a plain reference, packing, mirrored records, level choice."""

from __future__ import annotations

import math

import numpy as np
import pytest

from engine import World
from engine.character.procedural import WalkerSpec, make_walker
from engine.impostor.baker import BakeParams, bake
from engine.impostor.layouts import LatLongLayout
from engine.impostor.lod import build_levels, halve, level_texels
from engine.render.light_code import octahedral_uv, unit_from_octahedral
from engine.render.crowd import RenderSettings
from systems.rendering import RenderPlugin, main_view


def halve_reference(albedo: np.ndarray, normal: np.ndarray):
    """Plain loops over the levels' format: each 2 x 2 block takes the region covering the most area among its
    covered texels (ties to the first in scan order), that region's coverage-weighted colour, normal and depth,
    and the block's covered fraction (texels past an odd edge empty)."""
    h, w = albedo.shape[:2]
    out_a = np.zeros(((h + 1) // 2, (w + 1) // 2, 4), np.uint8)
    out_n = np.zeros_like(out_a)
    for i in range(out_a.shape[0]):
        for j in range(out_a.shape[1]):
            block = [(y, x) for y in (2 * i, 2 * i + 1) for x in (2 * j, 2 * j + 1)
                     if y < h and x < w and albedo[y, x, 3] != 0]
            if not block:
                continue
            cover = {t: normal[t][2] / 255.0 for t in block}
            area = {}
            for t in block:
                area[albedo[t][3]] = area.get(albedo[t][3], 0.0) + cover[t]
            best = max(area, key=lambda r: (area[r], -[albedo[t][3] for t in block].index(r)))
            pick = [t for t in block if albedo[t][3] == best]
            c = np.array([max(cover[t], 1e-6) for t in pick])
            colour = (c[:, None] * np.array([albedo[t][:3] for t in pick], float)).sum(axis=0) / c.sum()
            out_a[i, j, :3] = np.minimum(255, colour + 0.5).astype(np.uint8)
            out_a[i, j, 3] = best
            units = unit_from_octahedral(*np.array([normal[t][:2] / 127.5 - 1.0 for t in pick]).T)
            u, v = octahedral_uv(*(c[:, None] * units).sum(axis=0))
            out_n[i, j, :2] = np.clip((0.5 * np.array([u, v]) + 0.5) * 255 + 0.5, 0, 255).astype(np.uint8)
            out_n[i, j, 2] = min(255, int(sum(cover.values()) / 4 * 255 + 0.5))
            out_n[i, j, 3] = min(255, int((c * [normal[t][3] for t in pick]).sum() / c.sum() + 0.5))
    return out_a, out_n


@pytest.mark.parametrize("shape", [(7, 5), (8, 8), (1, 1), (3, 1)])
def test_halving_matches_the_reference_and_never_averages_region_ids(shape):
    rng = np.random.default_rng(sum(shape))
    albedo = rng.integers(0, 256, (*shape, 4), dtype=np.uint8)
    albedo[..., 3] = rng.choice([0, 3, 7, 9], shape)
    normal = rng.integers(0, 256, (*shape, 4), dtype=np.uint8)
    normal[albedo[..., 3] == 0] = 0  # the levels' format: nothing where nothing is covered
    a, n = halve(albedo, normal)
    ra, rn = halve_reference(albedo, normal)
    assert np.array_equal(a[..., 3], ra[..., 3]), "region ids"
    assert np.abs(a.astype(int) - ra).max() <= 1 and np.abs(n.astype(int) - rn).max() <= 1
    assert set(np.unique(a[..., 3])) <= {0, 3, 7, 9}, "only ids that were there"


def test_level_zero_becomes_full_coverage_and_coverage_survives_halving():
    """From level 0 (covered or not) each level keeps the covered fraction of the level-0 texels beneath it."""
    rng = np.random.default_rng(5)
    albedo = np.zeros((16, 12, 4), np.uint8)
    albedo[..., 3] = rng.choice([0, 2, 5], (16, 12))
    normal = rng.integers(0, 256, (16, 12, 4), dtype=np.uint8)
    a, n = level_texels(albedo, normal)
    assert np.array_equal(n[..., 2], np.where(albedo[..., 3] > 0, 255, 0)) and np.array_equal(a, albedo)
    units = normal[..., :3] / 127.5 - 1.0
    decoded = unit_from_octahedral(n[..., 0] / 127.5 - 1.0, n[..., 1] / 127.5 - 1.0)
    covered = albedo[..., 3] > 0
    cosine = (decoded * units).sum(axis=-1) / np.linalg.norm(units, axis=-1)
    assert cosine[covered].min() > 0.999, "octahedral normals within 2.6 degrees"
    for _ in range(3):
        fraction = (n[..., 2] / 255.0)
        a, n = halve(a, n)
        expected = np.pad(fraction, ((0, fraction.shape[0] % 2), (0, fraction.shape[1] % 2)))
        expected = expected.reshape(n.shape[0], 2, n.shape[1], 2).mean(axis=(1, 3))
        assert np.abs(n[..., 2] / 255.0 - expected).max() <= 1 / 255 + 1e-9
    assert abs(n[..., 2].sum() / 255.0 * 64 - covered.sum()) < 0.02 * covered.sum() + 2, "area kept"


def test_levels_shrink_keep_every_sample_and_mirror_like_level_zero():
    model = make_walker(WalkerSpec(detail=8, keyframes=2))
    db = bake(model, LatLongLayout(8, 3), BakeParams(image_size=48, distance=10.0, mirror=True), progress=False)
    levels = build_levels(db)
    sizes = [db.tight_bytes] + [level.nbytes for level in levels]
    assert levels[0].nbytes < 0.6 * db.tight_bytes, "a quarter of every record's pixels, mirrored ones included"
    assert all(b <= 0.5 * a for a, b in zip(sizes[1:], sizes[2:])), sizes  # at most half: small crops stop
    # shrinking at a 4-pixel block, their slots aligned for compression
    record = int(np.flatnonzero(db.mirrored & (db.page >= 0))[0])
    x, y, w, h = db.rect[record]
    page = db.page[record]
    flipped = level_texels(db.albedo_pages[page][y:y + h, x:x + w][:, ::-1],
                           db.normal_pages[page][y:y + h, x:x + w][:, ::-1])
    for level in levels:
        assert np.array_equal(level.page >= 0, db.page >= 0)
        flipped = halve(*flipped)
        u0, v0, u1, v1 = level.uv[record]
        ph, pw = level.albedo_pages[level.page[record]].shape[:2]
        assert u0 < u1, "its own pixels, not its partner's flipped"
        got = level.albedo_pages[level.page[record]][round(v0 * ph):round(v1 * ph), round(u0 * pw):round(u1 * pw)]
        assert np.array_equal(got, flipped[0]), "the partner's crop flipped, then halved"
    assert build_levels(db)[0] is levels[0], "cached on the database"


def test_a_far_agent_samples_a_level_above_zero_and_a_near_one_level_zero():
    model = make_walker(WalkerSpec(detail=8, keyframes=2))
    db = bake(model, LatLongLayout(8, 3), BakeParams(image_size=64, distance=10.0), progress=False)
    world = World(seed=0, capacity=2)
    world.add_plugin(RenderPlugin(width=320, height=240, model=model, db=db, palettes=2,
                                  settings=RenderSettings(activation=0.0, texture_levels=3)))
    camera = main_view(world).camera
    camera.eye, camera.target = np.array([0.0, 1.0, 10.0]), np.array([0.0, 1.0, -60.0])
    world.spawn(2, position=[[0.0, 0.0, 0.0], [0.0, 0.0, -60.0]])
    world.step(0.0)
    draw = main_view(world).draw
    near, far = draw.lod[:2]
    focal = 240 / (2 * math.tan(camera.fovy / 2))
    bake_px = 64 / (2 * 10.0 * math.tan(math.asin(db.radius / 10.0)))
    assert near == round(max(0.0, math.log2(bake_px * 10.0 / focal))) and far >= 2 > near
    assert far == min(3, round(math.log2(bake_px * 70.0 / focal))), "the nearest power of two of texels per pixel"
    world.close()


def test_the_shader_draws_a_far_agent_from_its_level_and_a_near_one_from_level_zero():
    """The level pages share one texture array with level 0; painting every level above 0 pure red shows which
    texels each agent's pixels come from (only the albedo's colour changes: region ids and coverage stay)."""
    model = make_walker(WalkerSpec(detail=8, keyframes=2))
    db = bake(model, LatLongLayout(8, 3), BakeParams(image_size=64, distance=10.0), progress=False)
    for level in build_levels(db):  # cached on the database: the renderer loads these very pages
        for page in level.albedo_pages:
            page[page[..., 3] > 0, :3] = (255, 0, 0)
    world = World(seed=0, capacity=2)
    world.add_plugin(RenderPlugin(width=320, height=240, model=model, db=db, palettes=1,
                                  settings=RenderSettings(activation=0.0, texture_levels=3, antialias=False)))
    camera = main_view(world).camera
    camera.eye, camera.target = np.array([0.0, 1.0, 10.0]), np.array([0.0, 1.0, -60.0])
    world.spawn(2, position=[[-1.0, 0.0, 0.0], [8.0, 0.0, -60.0]])  # the far one clear of the near one
    world.step(0.0)
    image = main_view(world).target.read().astype(np.int64)
    draw = main_view(world).draw
    assert draw.lod[0] == 0 and draw.lod[1] >= 2
    shown = np.abs(image - image[0, 0]).sum(axis=2) > 6  # not sky
    red = (image[..., 0] > 8) & (image[..., 1] < 0.3 * image[..., 0]) & (image[..., 2] < 0.3 * image[..., 0])
    clip = camera.view_proj_rel() @ np.r_[np.array([8.0, 0.9, -60.0]) - camera.eye, 1.0]
    x, y = (clip[0] / clip[3] * 0.5 + 0.5) * 320, (1 - (clip[1] / clip[3] * 0.5 + 0.5)) * 240
    far = np.zeros_like(shown)
    far[max(int(y) - 8, 0): int(y) + 8, max(int(x) - 6, 0): int(x) + 6] = True
    assert (shown & far).sum() >= 3 and (red & shown & far).sum() == (shown & far).sum(), "far: level pages"
    assert (shown & ~far).sum() > 200 and (red & ~far).sum() == 0, "near: level 0"
    world.close()
