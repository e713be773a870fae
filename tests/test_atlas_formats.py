"""Compressed atlases: the block encoders against plain decoders and the GL driver, ids kept exact, crowd frames."""

from __future__ import annotations

import numpy as np
import pytest

from engine import World
from engine.character.procedural import WalkerSpec, make_walker
from engine.errors import InvalidValueError
from engine.gl import headless_context
from engine.image_metrics import psnr
from engine.impostor.baker import BakeParams, bake
from engine.impostor.layouts import LatLongLayout
from engine.render import block_compression as bc
from engine.render.atlas_formats import DXT3, DXT5, FORMATS, atlas_format, compressed_array, upload_pages
from engine.render.crowd import RenderSettings
from engine.render.frame import SKY
from engine.render.scene_gpu import SceneGPU
from systems.rendering import RenderPlugin, main_view

RNG = np.random.default_rng(11)


def gradient_stack(layers=2, h=32, w=48):
    yy, xx = np.mgrid[0:h, 0:w]
    stack = np.zeros((layers, h, w, 4), np.uint8)
    stack[0, ..., 0], stack[0, ..., 1], stack[0, ..., 2] = xx * 255 // w, yy * 255 // h, 90
    stack[0, ..., 3] = (xx * 3 + yy * 2) % 256
    stack[1:] = RNG.integers(0, 256, (layers - 1, h, w, 4))
    return stack


def gl_decoded(blocks, shape, gl_format):
    layers, h, w = shape
    texture = compressed_array(headless_context(), blocks.reshape(-1), (w, h, layers), gl_format)
    out = np.frombuffer(texture.read(), np.uint8).reshape(layers, h, w, 4).astype(np.float64)
    texture.release()
    return out


@pytest.mark.parametrize("alpha, gl_format", [("explicit", DXT3), ("smooth", DXT5)])
def test_our_blocks_decode_alike_in_numpy_and_in_the_gl_driver(alpha, gl_format):
    stack = gradient_stack()
    blocks = bc.encode(stack, alpha)
    gl = gl_decoded(blocks, stack.shape[:3], gl_format)
    colour = bc.decode_colour(blocks[..., 8:])
    decoded_alpha = (bc.decode_explicit_alpha(blocks[..., :8]) if alpha == "explicit"
                     else bc.decode_interpolated_alpha(blocks[..., :8]))
    assert np.abs(gl[..., :3] - colour).max() <= 1.5, "thirds rounded either way, nothing more"
    assert np.abs(gl[..., 3] - decoded_alpha).max() <= 1.5
    error = (colour[0] - stack[0, ..., :3]) ** 2
    assert 10 * np.log10(255 ** 2 / error.mean()) > 35, "a smooth gradient keeps > 35 dB"
    alpha_error = np.abs(decoded_alpha[0] - stack[0, ..., 3].astype(float)).max()
    assert alpha_error <= (8.5 if alpha == "explicit" else 255 / 14 + 0.5)


def test_a_flat_block_is_its_colour_in_565_and_sizes_must_be_multiples_of_4():
    stack = np.zeros((1, 4, 8, 4), np.uint8)
    stack[..., :4, :3] = (200, 100, 50)
    stack[..., 4:, :3] = (0, 0, 0)
    colour = bc.decode_colour(bc.encode(stack, "smooth")[..., 8:])
    assert np.abs(colour[0, :, :4] - (200, 100, 50)).max() <= 4 and (colour[0, :, 4:] == 0).all()
    with pytest.raises(ValueError, match="multiples of 4"):
        bc.encode(np.zeros((1, 6, 8, 4), np.uint8), "smooth")


def test_filling_empty_texels_matches_the_reference_and_keeps_covered_ones():
    stack = RNG.integers(0, 256, (2, 16, 24, 4)).astype(np.uint8)
    covered = RNG.random((2, 16, 24)) < 0.6
    covered[0, :4, :4] = False  # an empty block stays as it is
    covered[0, 4:8, :4] = True  # a full one too
    want = bc.fill_empty_reference(stack, covered)
    got = stack.copy()
    bc.fill_empty(got, covered)
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(got[covered], stack[covered])


def test_ids_on_the_bc3_palette_come_back_exactly_through_the_driver():
    ids = RNG.integers(0, 6, (1, 16, 16)).astype(np.uint8)
    ids[0, :4, :4] = 0  # empty and every id in one block
    stack = np.zeros((1, 16, 16, 4), np.uint8)
    stack[..., 3] = ids
    blocks = bc.encode(stack, "palette")
    assert (np.round(bc.decode_interpolated_alpha(blocks[..., :8])) == ids * 51).all()
    gl = gl_decoded(blocks, (1, 16, 16), DXT5)[..., 3]
    assert (np.round(gl / 255 * 5) == ids).all(), "the shader's rule: round(alpha * 5)"
    assert ((gl == 0) == (ids == 0)).all(), "empty texels are exactly 0"


@pytest.mark.parametrize("name", sorted(FORMATS))
def test_every_format_keeps_each_texels_region_and_coverage(name):
    fmt = FORMATS[name]
    ids = RNG.integers(0, min(fmt.max_regions, 5) + 1, (1, 20, 28)).astype(np.uint8)
    albedo = RNG.integers(0, 256, (20, 28, 4)).astype(np.uint8)
    albedo[..., 3] = ids[0]
    normal = RNG.integers(0, 256, (20, 28, 4)).astype(np.uint8)
    arrays = upload_pages(headless_context(), [albedo], [normal], fmt)
    assert arrays.size == (28, 20), "layers padded to multiples of 4"
    source = arrays.ids if fmt.separate_ids else arrays.albedo
    read = np.frombuffer(source.read(), np.uint8).reshape(20, 28, -1)[..., -1 if not fmt.separate_ids else 0]
    decoded = np.round(read / 255 * fmt.region_scale) if not fmt.separate_ids else read
    np.testing.assert_array_equal(decoded, ids[0])
    assert arrays.nbytes == pytest.approx(28 * 20 * fmt.bytes_per_texel)
    arrays.release()


def test_a_format_refuses_more_regions_than_it_keeps():
    with pytest.raises(InvalidValueError, match="at most 5 region ids"):
        atlas_format("bc3").check(6)
    with pytest.raises(InvalidValueError, match="atlas format"):
        atlas_format("dxt9")
    with pytest.raises(InvalidValueError, match="atlas format"):
        RenderSettings(atlas_format="png")


def test_compressed_crowd_frames_keep_the_silhouettes_and_the_colours():
    model = make_walker(WalkerSpec(detail=10, keyframes=2))
    db = bake(model, LatLongLayout(16, 4), BakeParams(image_size=64, distance=12.0), progress=False)
    world = World(seed=0, capacity=20)
    world.add_plugin(RenderPlugin(width=200, height=120, model=model, db=db, palettes=8,
                                  settings=RenderSettings(activation=0.0, antialias=False, texture_levels=0)))
    xs = np.linspace(-4, 4, 20)
    world.spawn(20, position=np.stack([xs, np.zeros(20), np.linspace(0, 6, 20)], axis=1),
                heading=np.linspace(0, 6, 20))
    world.agents["palette"] = np.arange(20) % 8
    camera = main_view(world).camera
    camera.eye, camera.target = np.array([0.0, 2.0, 14.0]), np.array([0.0, 1.0, 0.0])
    frames = {}
    for name in FORMATS:
        world.resource(RenderSettings).atlas_format = name
        world.step(0.0)
        assert world.resource(SceneGPU).crowd.format.name == name
        frames[name] = main_view(world).target.read().astype(np.float64) / 255
    world.resource(RenderSettings).atlas_format = "rgba8"
    world.agents["palette"] = (np.arange(20) + 1) % 8  # the control: every agent in another's colours
    world.step(0.0)
    control = main_view(world).target.read().astype(np.float64) / 255
    sky = np.array(SKY)
    shown = {name: np.abs(f - sky).sum(axis=2) > 0.02 for name, f in frames.items()}
    floor = psnr(control, frames["rgba8"], shown["rgba8"])
    assert floor < 20
    for name in ("bc2", "bc3", "bc7"):
        assert (shown[name] == shown["rgba8"]).mean() > 0.999, f"{name}: the same silhouettes (level 0)"
        value = psnr(frames[name], frames["rgba8"], shown["rgba8"] | shown[name])
        assert value > 25, f"{name}: {value:.1f} dB against the RGBA8 frame (other colours: {floor:.1f})"
    world.close()


def test_small_pages_share_layers_and_keep_their_own_rows():
    from engine.render.atlas_formats import array_uv, place_pages

    sizes = np.array([[64, 64], [64, 20], [32, 40], [64, 16], [64, 64], [48, 4]])
    placement = place_pages(sizes)
    assert placement.size == (64, 64) and placement.layers < len(sizes)
    for layer in range(placement.layers):
        rows = [(int(placement.y[i]), int(placement.y[i] + sizes[i, 1])) for i in np.flatnonzero(placement.layer == layer)]
        rows.sort()
        assert all(a[1] <= b[0] for a, b in zip(rows, rows[1:])) and rows[-1][1] <= 64, "stacked, not overlapping"
    assert (placement.y % 4 == 0).all(), "on compression blocks"
    images = [np.zeros((h, w, 4), np.uint8) for w, h in sizes]
    uv = array_uv(np.array([[0.0, 0.0, 1.0, 1.0]] * len(sizes)), np.arange(len(sizes)), images, placement)
    np.testing.assert_allclose(uv[:, 1] * 64, placement.y)
    np.testing.assert_allclose(uv[:, 3] * 64, placement.y + sizes[:, 1])
    np.testing.assert_allclose(uv[:, 2] * 64, sizes[:, 0])


def test_auto_keeps_rgba8_while_it_fits_the_budget_then_compresses(monkeypatch):
    from engine.render import atlas_formats
    from engine.render.atlas_formats import resolve_format

    pages = np.array([[4096, 4096]] * 3)
    assert resolve_format("auto", pages, 5).name == "rgba8"  # 3 layers of 64 MB
    monkeypatch.setattr(atlas_formats, "BUDGET_BYTES", 100 << 20)
    assert resolve_format("auto", pages, 5).name == "bc2"
    assert resolve_format("auto", pages, 20).name == "bc7", "more regions than BC2's alpha keeps"
    assert resolve_format("bc3", pages, 5).name == "bc3", "a format asked for is kept"
