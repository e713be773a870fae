"""Texture levels: majority downsampling against a plain reference, packing, mirrored records, level choice."""

from __future__ import annotations

import math

import numpy as np
import pytest

from engine import World
from engine.character.procedural import WalkerSpec, make_walker
from engine.impostor.baker import BakeParams, bake
from engine.impostor.layouts import LatLongLayout
from engine.impostor.lod import build_levels, halve
from engine.render.crowd import RenderSettings
from systems.rendering import RenderPlugin, main_view


def halve_reference(albedo: np.ndarray, normal: np.ndarray):
    """Plain loops: each 2 x 2 block takes its majority region (empty wins a tie only against nothing)."""
    h, w = albedo.shape[:2]
    out_a = np.zeros(((h + 1) // 2, (w + 1) // 2, 4), np.uint8)
    out_n = np.zeros_like(out_a)
    for i in range(out_a.shape[0]):
        for j in range(out_a.shape[1]):
            block_a = albedo[2 * i: 2 * i + 2, 2 * j: 2 * j + 2].reshape(-1, 4)
            block_n = normal[2 * i: 2 * i + 2, 2 * j: 2 * j + 2].reshape(-1, 4)
            ids = block_a[:, 3].astype(int)
            regions = [r for r in ids if r != 0]
            if not regions:
                continue
            counts = {r: regions.count(r) for r in regions}
            best = max(counts, key=lambda r: (counts[r], -list(ids).index(r)))
            if (ids == 0).sum() > counts[best]:
                continue
            pick = ids == best
            out_a[i, j, :3] = np.minimum(255, block_a[pick, :3].astype(float).mean(axis=0) + 0.5).astype(np.uint8)
            out_a[i, j, 3] = best
            v = (block_n[pick, :3] / 127.5 - 1.0).sum(axis=0)
            v = v / np.linalg.norm(v) if np.linalg.norm(v) > 0 else v
            out_n[i, j, :3] = np.clip((v + 1.0) * 127.5 + 0.5, 0, 255).astype(np.uint8)
            out_n[i, j, 3] = min(255, int(block_n[pick, 3].astype(float).mean() + 0.5))
    return out_a, out_n


@pytest.mark.parametrize("shape", [(7, 5), (8, 8), (1, 1), (3, 1)])
def test_halving_matches_the_reference_and_never_averages_region_ids(shape):
    rng = np.random.default_rng(sum(shape))
    albedo = rng.integers(0, 256, (*shape, 4), dtype=np.uint8)
    albedo[..., 3] = rng.choice([0, 3, 7, 9], shape)
    normal = rng.integers(0, 256, (*shape, 4), dtype=np.uint8)
    a, n = halve(albedo, normal)
    ra, rn = halve_reference(albedo, normal)
    assert np.array_equal(a[..., 3], ra[..., 3]), "region ids"
    assert np.abs(a.astype(int) - ra).max() <= 1 and np.abs(n.astype(int) - rn).max() <= 1
    assert set(np.unique(a[..., 3])) <= {0, 3, 7, 9}, "only ids that were there"


def test_levels_shrink_keep_every_sample_and_mirror_like_level_zero():
    model = make_walker(WalkerSpec(detail=8, keyframes=2))
    db = bake(model, LatLongLayout(8, 3), BakeParams(image_size=48, distance=10.0, mirror=True), progress=False)
    levels = build_levels(db)
    sizes = [db.tight_bytes] + [level.nbytes for level in levels]
    assert all(b < 0.5 * a for a, b in zip(sizes, sizes[1:])), sizes
    for level in levels:
        assert np.array_equal(level.page >= 0, db.page >= 0)
        for record in np.flatnonzero(db.mirrored):
            src = db.source[record]
            assert np.allclose(level.uv[record], level.uv[src][[2, 1, 0, 3]]), "U flipped as at level 0"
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
