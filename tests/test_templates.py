"""Several templates in one crowd: merged databases, the template column, pixels per template, distinct bodies."""

from __future__ import annotations

import moderngl
import numpy as np
import pytest

from engine import World
from engine.camera import look_at, orthographic
from engine.character.gpu import MeshRenderer, gbuffer
from engine.character.procedural import CROWD, WalkerSpec, make_walker
from engine.character.template import load_templates
from engine.errors import InvalidValueError
from engine.gl import headless_context
from engine.impostor.baker import BakeParams, bake
from engine.impostor.layouts import LatLongLayout, OctahedralLayout
from engine.render.crowd import CrowdTemplate, RenderSettings
from engine.render.crowd_gpu import sample_table
from engine.render.frame import SKY
from engine.render.templates import TemplateMismatchError, TemplateSource, assign_templates, merge_databases
from systems.rendering import RenderPlugin, main_view

W, H = 240, 120
LAYOUT, PARAMS = LatLongLayout(16, 4), BakeParams(image_size=64, distance=12.0)
BODIES = ("tall", "stocky", "teen")


@pytest.fixture(scope="module")
def sources():
    out = []
    for variant in BODIES:
        spec = WalkerSpec(**{**_variant(variant), "detail": 10, "keyframes": 4})
        model = make_walker(spec)
        out.append(TemplateSource(model, bake(model, LAYOUT, PARAMS, progress=False)))
    return tuple(out)


def _variant(name):
    from engine.character.procedural import VARIANTS
    return VARIANTS[name]


def crowd_world(sources, templates, polygons=False, n=3, levels=1):
    world = World(seed=0, capacity=n)
    world.add_plugin(RenderPlugin(width=W, height=H, templates=sources, palettes=1,
                                  settings=RenderSettings(activation=12.0 if polygons else 0.0, polygons=polygons,
                                                          texture_levels=levels)))
    x = np.linspace(-3.0, 3.0, n)
    world.spawn(n, position=np.stack([x, np.zeros(n), np.zeros(n)], axis=1), heading=0.0)
    world.agents["template"] = np.asarray(templates, np.int32)
    camera = main_view(world).camera
    camera.eye, camera.target = np.array([0.0, 1.0, 6.0]), np.array([0.0, 1.0, 0.0])
    return world


def agent_columns(image) -> list[slice]:
    """Column ranges of the three agents of ``image``, split halfway between their blobs."""
    cols = np.flatnonzero(image.any(axis=0))
    gaps = np.flatnonzero(np.diff(cols) > 2)
    assert len(gaps) == 2, "three separate agents"
    cuts = [0, *((cols[g] + cols[g + 1]) // 2 for g in gaps), image.shape[1]]
    return [slice(int(a), int(b)) for a, b in zip(cuts[:-1], cuts[1:])]


def coverage(world):
    world.step(0.0)
    image = main_view(world).target.read().astype(np.int64)
    sky = np.round(np.array(SKY) * 255).astype(np.int64)
    return np.abs(image - sky).sum(axis=2) > 6


def iou(a, b):
    return (a & b).sum() / max((a | b).sum(), 1)


@pytest.mark.parametrize("polygons, levels", [(False, 0), (False, 1), (True, 0)],
                         ids=["impostors level 0", "impostors level 1", "polygons"])
def test_a_crowd_of_three_templates_draws_each_agent_with_its_own_silhouette(sources, polygons, levels):
    """Each agent's pixels match a crowd of only its template, and not the other templates'."""
    mixed = crowd_world(sources, [0, 1, 2], polygons, levels=levels)
    got = coverage(mixed)
    if polygons:
        assert main_view(mixed).draw.n_polygons == 3, "all three drawn as polygons"
    else:
        assert main_view(mixed).draw.lod[:3].tolist() == [levels] * 3, f"every agent at texture level {levels}"
    mixed.close()
    alone = []
    for t in range(3):
        world = crowd_world((sources[t],), [0, 0, 0], polygons, levels=levels)
        alone.append(coverage(world))
        world.close()
    for t, columns in enumerate(agent_columns(alone[0])):
        own = iou(got[:, columns], alone[t][:, columns])
        others = [iou(got[:, columns], alone[u][:, columns]) for u in range(3) if u != t]
        assert got[:, columns].sum() > 100
        assert own > 0.99, f"agent {t} is drawn with its template's silhouette (IoU {own:.3f})"
        assert max(others) < own - 0.1, f"agent {t} differs from the other templates ({others} vs {own:.3f})"


def test_changing_an_agents_template_changes_its_picture_next_frame(sources):
    world = crowd_world(sources, [0, 0, 0])
    before = coverage(world)
    world.agents["template"] = np.array([0, 2, 0], np.int32)
    after = coverage(world)
    left, middle, right = agent_columns(before)
    assert iou(before[:, middle], after[:, middle]) < 0.85, "the middle agent changed body"
    for side in (left, right):
        assert (before[:, side] == after[:, side]).all(), "the others did not"
    with pytest.raises(InvalidValueError, match="template"):
        world.agents["template"] = np.array([0, 3, 0], np.int32)  # no fourth template: refused, nothing written
    assert world.agents["template"].tolist() == [0, 2, 0]
    world.close()


def test_the_template_column_survives_a_snapshot(sources, tmp_path):
    world = crowd_world(sources, [2, 0, 1])
    world.save(tmp_path / "crowd.npz")
    world.agents["template"] = np.zeros(3, np.int32)
    world.load(tmp_path / "crowd.npz")
    assert world.agents["template"].tolist() == [2, 0, 1]
    world.close()


def test_a_database_baked_for_another_layout_or_size_is_refused(sources):
    model = sources[0].model
    for layout, params, what in ((OctahedralLayout(6), PARAMS, "view layout"),
                                 (LAYOUT, BakeParams(image_size=48, distance=12.0), "image size"),
                                 (LAYOUT, BakeParams(image_size=64, distance=12.0, keyframes=2), "keyframe count")):
        other = TemplateSource(model, bake(model, layout, params, progress=False))
        world = World(seed=0)
        with pytest.raises(TemplateMismatchError, match=what):
            world.add_plugin(RenderPlugin(width=W, height=H, templates=(sources[1], other)))
        world.close()


def test_merged_records_are_each_templates_own(sources):
    dbs = [s.db for s in sources]
    merged = merge_databases(dbs)
    assert merged.keyframes == 3 * dbs[0].keyframes and merged.count == sum(db.count for db in dbs)
    first_page, first_record = 0, 0
    for db in dbs:
        block = slice(first_record, first_record + db.count)
        np.testing.assert_array_equal(merged.page[block], np.where(db.page >= 0, db.page + first_page, -1))
        np.testing.assert_array_equal(merged.source[block], db.source + first_record)
        np.testing.assert_array_equal(merged.corners[block], db.corners)
        drawn = np.flatnonzero(db.page >= 0)[:5]
        for r in drawn:  # the same pixels behind each record
            x, y, w, h = db.rect[r]
            mine = db.albedo_pages[db.page[r]][y:y + h, x:x + w]
            theirs = merged.albedo_pages[merged.page[first_record + r]][y:y + h, x:x + w]
            np.testing.assert_array_equal(mine, theirs)
        first_page, first_record = first_page + len(db.albedo_pages), first_record + db.count
    template = CrowdTemplate(tuple(_members(sources)), np.ones((1, 5, 3), np.float32))
    centre_y, radius = template.sphere
    for db in dbs:  # the crowd's sphere holds every template's
        assert abs(db.centre[1] - centre_y) + db.radius <= radius + 1e-6
    table = sample_table(dbs[2])
    np.testing.assert_allclose(table[:, 6, 2:], np.tile([dbs[2].radius, dbs[2].centre[1]], (dbs[2].count, 1)),
                               rtol=1e-6)


def _members(sources):
    from engine.render.templates import TemplateMember
    return [TemplateMember(s.model, s.db) for s in sources]


def test_templates_are_assigned_in_exact_proportion_to_their_weights():
    rng = np.random.default_rng(3)
    rows = assign_templates(np.array([0.3, 0.5, 0.2, 0.0]), 1001, rng)
    assert np.bincount(rows, minlength=4).tolist() == [300, 501, 200, 0]
    assert assign_templates(np.array([1.0]), 0, rng).shape == (0,)
    assert len(set(rows[:50].tolist())) > 1, "in a random order, not in blocks"


def test_character_specs_give_weights_and_bad_ones_are_refused():
    sources = load_templates(["crowd:weight=2", "default:slim:weight=1"])
    assert [s.weight for s in sources] == [0.5] * len(CROWD) + [1.0]
    with pytest.raises(InvalidValueError, match="weight"):
        load_templates(["default:weight=-1"])
    with pytest.raises(InvalidValueError, match="must not all be 0"):
        load_templates(["default:weight=0"])
    with pytest.raises(InvalidValueError, match="only a weight"):
        load_templates(["crowd:height=2"])
    with pytest.raises(InvalidValueError, match="at least one"):
        load_templates([])


def silhouette(ctx, model, side: bool, px: int = 128) -> np.ndarray:
    """(px, px) bool: keyframe 0 of ``model`` seen orthographically from the front (+Z) or the side (+X), a 2.2 m
    square standing on the ground."""
    fbo = gbuffer(ctx, px, px)
    fbo.use()
    fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
    ctx.enable(moderngl.DEPTH_TEST)
    eye = np.array([5.0, 1.1, 0.0]) if side else np.array([0.0, 1.1, 5.0])
    mvp = orthographic(1.1, 1.1, 0.1, 10.0) @ look_at(eye, np.array([0.0, 1.1, 0.0]), np.array([0.0, 1.0, 0.0]))
    renderer = MeshRenderer(ctx, model)
    renderer.draw(0, mvp, eye / np.linalg.norm(eye))
    alpha = np.frombuffer(fbo.color_attachments[0].read(), np.uint8).reshape(px, px, 4)[..., 3]
    renderer.release()
    fbo.release()
    return alpha > 0


def test_the_default_crowds_bodies_differ_pairwise_in_silhouette():
    ctx = headless_context()
    models = [make_walker(WalkerSpec(**{**_variant(v), "detail": 12})) for v in CROWD]
    assert len(models) >= 4
    for side in (False, True):
        masks = [silhouette(ctx, m, side) for m in models]
        for i in range(len(masks)):
            assert masks[i].sum() > 500
            for j in range(i + 1, len(masks)):
                value = iou(masks[i], masks[j])
                assert value <= 0.9, f"{CROWD[i]} and {CROWD[j]} look alike from the {'side' if side else 'front'}"


def test_the_state_order_is_a_stable_sort_by_record_then_level():
    from systems.impostor_select.kernels import order_by_state
    from systems.impostor_select.system import order_instances

    rng = np.random.default_rng(5)
    n, records, levels = 500, 40, 3
    choice = rng.integers(0, records, n).astype(np.int32)
    level = rng.integers(0, levels, n).astype(np.int32)
    rows = rng.permutation(n)[:300].astype(np.int32)
    out = np.empty_like(rows)
    order_by_state(rows, choice, level, levels, records, out)
    want = rows[np.lexsort((level[rows], choice[rows]))]  # lexsort is stable: ties keep the given order
    np.testing.assert_array_equal(out, want)
    for order in ("page", "state", "agent"):
        again = rows.copy()
        order_instances(order, again, choice, level, levels, records)
        assert sorted(again.tolist()) == sorted(rows.tolist()), "the same agents, reordered"
        if order == "agent":
            assert (np.diff(again) > 0).all()
        if order == "page":
            np.testing.assert_array_equal(again, rows)
    with pytest.raises(InvalidValueError, match="instance_order"):
        RenderSettings(instance_order="random")


def test_every_draw_order_gives_the_same_picture(sources):
    world = crowd_world(sources, [0, 1, 2])
    images = []
    for order in ("page", "state", "agent"):
        world.resource(RenderSettings).instance_order = order
        world.step(0.0)
        images.append(main_view(world).target.read())
    assert all((image == images[0]).all() for image in images[1:])
    world.close()


def test_a_crowd_with_more_records_than_a_texture_is_tall_draws_its_last_template(sources):
    """70 templates of 256 records: 17,920 rows would pass llvmpipe's 16,384-texel limit, so the sample table wraps
    its records (sample_texel); the last template's agent still shows its silhouette."""
    many = tuple(sources[t % 3] for t in range(70))
    world = crowd_world(many, [0, 0, 69], levels=0)
    assert world.resource(CrowdTemplate).db.count == 70 * sources[0].db.count > 16_384
    got = coverage(world)
    world.close()
    alone = crowd_world((sources[0],), [0, 0, 0], levels=0)
    want = coverage(alone)
    alone.close()
    right = agent_columns(want)[2]
    assert iou(got[:, right], want[:, right]) > 0.99, "template 69 is a copy of template 0"
