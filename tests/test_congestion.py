"""Congestion routing: density on the field's grid, Weidmann's slowdown, fields recomputed round crowds."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from engine import World
from engine.city.model import City
from engine.errors import InvalidValueError
from systems.congestion import (ALL_WORK, FACTOR_ROWS, MAX_SLOWDOWN, WINDOW, Congestion, FactorPass, RerouteSchedule,
                                box_sum, congestion_factor, crowd_counts, crowd_density, factor_table, walkable_area,
                                weidmann_speed, window_half)
from systems.goals import FlowField
from systems.goals import reference as goal_reference
from systems.goals.kernels import cost_bounds, weighted_cost
from systems.navigation import NavigationPlugin
from systems.navigation_settings import NavigationSettings


def box(x0, z0, x1, z1):
    return np.array([(x0, z0), (x1, z0), (x1, z1), (x0, z1)], float)


def test_weidmann_speed_at_its_ends_and_between():
    rho = np.array([0.0, 0.5, 1.0, 2.0, 3.0, 5.4, 8.0])
    v = weidmann_speed(rho)
    assert v[0] == pytest.approx(1.34) and v[-2] == 0.0 and v[-1] == 0.0
    assert (np.diff(v) <= 0).all() and np.isfinite(v).all()
    assert v[2] == pytest.approx(1.34 * (1 - math.exp(-1.913 * (1 - 1 / 5.4))))
    # the peak specific flow rho v is about 1.2 /m/s (the curve the ring scenario compares with)
    grid = np.linspace(0.1, 5.4, 2000)
    assert (grid * weidmann_speed(grid)).max() == pytest.approx(1.22, abs=0.03)


def test_crowd_counts_match_a_histogram_and_skip_bad_positions():
    rng = np.random.default_rng(0)
    position = np.zeros((600, 3), np.float32)
    position[:, 0] = rng.uniform(-3, 13, 600)
    position[:, 2] = rng.uniform(-2, 9, 600)
    position[:5, 0] = [np.nan, np.inf, -np.inf, 1e19, -1e19]  # not finite, or an int() overflow if unguarded
    out = np.empty((14, 20), np.float32)
    crowd_counts(position, -1.0, 0.5, 2.0, out)
    ok = np.isfinite(position[:, 0])
    hist, _, _ = np.histogram2d(position[ok, 2], position[ok, 0], bins=[14, 20], range=[[0.5, 7.5], [-1.0, 9.0]])
    np.testing.assert_array_equal(out, hist)


def test_box_sum_matches_a_plain_loop():
    rng = np.random.default_rng(1)
    values = rng.random((9, 13))
    for half in (0, 1, 3, 20):
        expect = np.array([[values[max(i - half, 0):i + half + 1, max(j - half, 0):j + half + 1].sum()
                            for j in range(13)] for i in range(9)])
        np.testing.assert_allclose(box_sum(values, half), expect)


def test_box_sum_adds_in_cumsums_order_bit_for_bit():
    """The kernel's running sums are numpy's cumsum differences to the bit (the crowd's routes depend on them)."""
    def by_cumsum(values, half):
        out = np.asarray(values, np.float64)
        for axis in (0, 1):
            c = np.cumsum(out, axis=axis)
            c = np.concatenate([np.zeros_like(np.take(c, [0], axis=axis)), c], axis=axis)
            n = out.shape[axis]
            out = np.take(c, np.minimum(np.arange(n) + half + 1, n), axis=axis) - np.take(
                c, np.maximum(np.arange(n) - half, 0), axis=axis)
        return out

    rng = np.random.default_rng(2)
    for shape, half in (((37, 51), 2), ((5, 300), 7), ((1, 1), 0), ((64, 3), 40), ((300, 700), 2)):
        values = (rng.random(shape) * 10).astype(np.float32)
        np.testing.assert_array_equal(box_sum(values, half), by_cumsum(values, half))
    assert box_sum(np.zeros((0, 4)), 1).shape == (0, 4)
    for bad, half in ((np.zeros(5), 1), (np.zeros((3, 3)), -1)):
        with pytest.raises(InvalidValueError, match="box_sum"):
            box_sum(bad, half)


def field_world(footprints, bounds, goals, n=0, settings=None, capacity=10):
    city = City(footprints, np.full(len(footprints), 3.0), bounds)
    world = World(seed=0, capacity=max(capacity, n, 1))
    plugin = NavigationPlugin(city=city, cell=0.5, goal_points=np.array(goals, float),
                              settings=settings or NavigationSettings())
    world.add_plugin(plugin)
    return world, plugin


def test_density_is_agents_per_walkable_square_metre():
    world, plugin = field_world([box(0.0, 0.0, 10.0, 30.0)], [-10, -10, 20, 40], [(-5.0, 0.0)])
    field = world.resource(FlowField)
    position = np.zeros((4, 3), np.float32)
    position[:, 0], position[:, 2] = [-5.1, -4.9, -5.1, -4.9], [5.1, 5.1, 4.9, 4.9]  # 4 in open ground
    rho = crowd_density(position, field)
    i, j = int((5.0 - field.z0) / field.cell), int((-5.0 - field.x0) / field.cell)
    side = (2 * window_half(field.cell) + 1) * field.cell
    assert side == pytest.approx(WINDOW)
    assert rho[i, j] == pytest.approx(4 / side ** 2)  # the window is all walkable here
    position[:, 0] += 4.85  # against the building's wall: the window is part building, the same 4 are denser
    rho_wall = crowd_density(position, field)
    j = int((-0.25 - field.x0) / field.cell)
    assert rho_wall[i, j] > rho[i, j]
    assert (crowd_density(np.zeros((0, 3), np.float32), field) == 0).all()
    assert (congestion_factor(np.zeros((0, 3), np.float32), field, 3.0) == 1.0).all()
    area = walkable_area(field)  # kept by the system: the same densities as computed afresh
    np.testing.assert_array_equal(crowd_density(position, field, area), rho_wall)
    np.testing.assert_array_equal(congestion_factor(position, field, 3.0, area), congestion_factor(position, field, 3.0))


def test_congestion_factor_is_one_when_empty_and_capped_in_a_heap():
    world, _ = field_world([], [-10, -10, 10, 10], [(0.0, 0.0)])
    field = world.resource(FlowField)
    heap = np.zeros((500, 3), np.float32)  # everyone in one spot (a density far past rho_max)
    factor = congestion_factor(heap, field, 3.0)
    assert factor.dtype == np.float32 and np.isfinite(factor).all() and (factor >= 1.0).all()
    assert factor.max() == pytest.approx(1.0 + 3.0 * (MAX_SLOWDOWN - 1.0))
    assert factor[0, 0] == 1.0  # far from the heap


def factor_by_numpy(position, field, congestion):
    """The congestion factor composed of the numpy functions it is defined by (crowd_density, weidmann_speed)."""
    speed = weidmann_speed(crowd_density(position, field), 1.0)
    return (1.0 + congestion * (np.minimum(1.0 / np.maximum(speed, 1.0 / MAX_SLOWDOWN), MAX_SLOWDOWN) - 1.0)).astype(
        np.float32)


@pytest.mark.parametrize("cell", [0.5, 0.3, 2.0])
def test_congestion_factor_table_pass_is_the_numpy_composition(cell):
    """One pass reading a table of whole counts against numpy's functions over the whole grid: the same factors
    (to the last bit of float32, the exponentials being two libraries'), near walls, past rho_max in a heap, on
    the grid's edges and with agents off it or not finite."""
    city = City([box(0.0, 0.0, 6.0, 9.0), box(10.0, -4.0, 11.0, 14.0)], np.full(2, 3.0), [-12, -10, 22, 18])
    world = World(seed=0, capacity=10)
    world.add_plugin(NavigationPlugin(city=city, cell=cell, goal_points=np.array([[-8.0, 0.0]]),
                                      settings=NavigationSettings()))
    field = world.resource(FlowField)
    rng = np.random.default_rng(int(cell * 10))
    position = np.zeros((3000, 3), np.float32)
    position[:, 0], position[:, 2] = rng.uniform(-14, 24, 3000), rng.uniform(-12, 20, 3000)
    position[:400, 0], position[:400, 2] = rng.normal(7.0, 0.3, 400), rng.normal(-5.0, 0.3, 400)  # a heap
    position[400:410, 0] = [np.nan, np.inf, -np.inf, 1e19, -1e19, -12.0, 21.999, 22.0, -11.99, 0.0]
    for congestion in (0.5, 3.0, 100.0):
        got, want = congestion_factor(position, field, congestion), factor_by_numpy(position, field, congestion)
        np.testing.assert_allclose(got, want, rtol=2.5e-7)
        assert (got == want).mean() > 0.999 and got.max() == pytest.approx(1.0 + congestion * (MAX_SLOWDOWN - 1.0))
    with pytest.raises(InvalidValueError, match="walkable area of shape"):
        congestion_factor(position, field, 3.0, np.ones((3, 3)))


def test_factor_pass_in_slices_is_the_whole_factor_bit_for_bit():
    """A FactorPass made over many calls (budgets of a cell, a block, odd sizes) is congestion_factor's factor, the
    crowd counted when the pass began; a budget of 0 makes nothing and a done pass takes no more. A new pass takes
    over a finished pass's arrays (and makes its own factor in them), not an unfinished one's."""
    world, _ = field_world([box(-2.0, -8.0, 2.0, 8.0)], [-30, -25, 30, 25], [(-6.0, 0.0), (6.0, 0.0)])
    field = world.resource(FlowField)
    rng = np.random.default_rng(3)
    position = np.c_[rng.uniform(-30, 30, 4000), np.zeros(4000), rng.uniform(-25, 25, 4000)].astype(np.float32)
    want = congestion_factor(position, field, 0.8)
    nz, nx = field.walkable.shape
    assert nz > 3 * FACTOR_ROWS  # several blocks
    for budget in (1, nx * FACTOR_ROWS, 3 * nx * FACTOR_ROWS + 5, ALL_WORK):
        factor = FactorPass(position.copy(), field, 0.8)
        position[:, 0] += 1.0  # the crowd moves on: the pass keeps its counts
        assert factor.advance(0) == 0 and factor.rows == 0
        made = 0
        while not factor.done:
            made += factor.advance(budget)
        assert made == nz * nx == factor.work and factor.advance(budget) == 0
        position[:, 0] -= 1.0
        np.testing.assert_array_equal(factor.factor, want)
    again = FactorPass(position[::2], field, 0.8, reuse=factor)  # another crowd on the finished pass's arrays
    assert again.factor is factor.factor and again.advance(ALL_WORK) == nz * nx
    np.testing.assert_array_equal(again.factor, congestion_factor(position[::2], field, 0.8))
    assert FactorPass(position, field, 0.8, reuse=FactorPass(position, field, 0.8)).factor is not factor.factor
    with pytest.raises(InvalidValueError, match="walkable area of shape"):
        FactorPass(position, field, 0.8, np.zeros((2, 2)))
    for bad in (position[:, [0, 2]], position[0]):  # xz only, or one row: refused before the kernel reads column 2
        with pytest.raises(InvalidValueError, match=r"must be \(n, 3\)"):
            FactorPass(bad, field, 0.8)
        with pytest.raises(InvalidValueError, match=r"must be \(n, 3\)"):
            crowd_density(bad, field)


def test_factor_table_ends_in_the_cap_and_is_one_on_empty_windows():
    for cells, square in ((25, 0.25), (9, 4.0), (49, 0.09)):
        table = factor_table(cells, square, 3.0)
        assert table.shape[1] == cells + 1 and (table[0] == 1.0).all() and (table[:, 0] == 1.0).all()
        assert (table[-1, 1:] == np.float32(1.0 + 3.0 * (MAX_SLOWDOWN - 1.0))).all()  # every count beyond: the cap
        assert (np.diff(table[:, 1:], axis=0) >= 0).all() and (np.diff(table[1:, 1:], axis=1) <= 0).all()
        c, w = np.meshgrid(np.arange(table.shape[0]), np.arange(1, cells + 1), indexing="ij")
        speed = weidmann_speed(c / (w * square), 1.0)
        want = (1.0 + 3.0 * (np.minimum(1.0 / np.maximum(speed, 1.0 / MAX_SLOWDOWN), MAX_SLOWDOWN) - 1.0))
        np.testing.assert_allclose(table[:, 1:], want.astype(np.float32), rtol=2.5e-7)


def test_reroute_schedule_covers_every_goal_once_per_period_and_survives_odd_steps():
    schedule = RerouteSchedule(8, 4.0)
    seen = np.concatenate([schedule.due(1 / 30) for _ in range(120)])  # 4 s
    assert sorted(seen.tolist()) == list(range(8))
    assert schedule.due(0.0).size == 0
    assert schedule.due(-1.0).size == 0
    assert sorted(schedule.due(1e9).tolist()) == list(range(8))  # a huge step: each goal once, not a billion
    assert schedule.due(1e-9).size == 0
    batched = RerouteSchedule(8, 4.0, batch=3)  # in threes, at the same rate: 15 of the 16 due in 8 s
    runs = [batched.due(1 / 30) for _ in range(240)]
    counts = np.bincount(np.concatenate(runs), minlength=8)
    assert {len(r) for r in runs} <= {0, 3} and counts.sum() == 15 and counts.min() >= 1 and counts.max() <= 2


def test_recompute_with_no_factor_is_the_built_field_and_refuses_bad_input():
    world, _ = field_world([box(-2.0, -8.0, 2.0, 8.0)], [-10, -10, 10, 10], [(-6.0, 0.0), (6.0, 0.0)])
    field = world.resource(FlowField)
    distance, heading = field.distance.copy(), field.heading.copy()
    field.recompute(np.array([1]), np.ones_like(field.cost))
    np.testing.assert_array_equal(field.distance, distance)
    np.testing.assert_array_equal(np.isnan(field.heading), np.isnan(heading))
    # the parallel kernel is the plain Dijkstra of each goal (checked against the relaxation reference)
    i, j = field.cells[0]
    np.testing.assert_allclose(field.distance[0], goal_reference.distance_field(field.walkable, field.cost,
                                                                                field.blocked, i, j, field.cell),
                               rtol=1e-6)
    for bad, message in ((np.full_like(field.cost, np.nan), ">= 1"), (np.full_like(field.cost, 0.5), ">= 1"),
                         (np.ones((3, 3), np.float32), "must be"), (np.ones_like(field.cost, bool), "numbers")):
        with pytest.raises(InvalidValueError, match=message):
            field.recompute(np.array([0]), bad)
    with pytest.raises(InvalidValueError, match="outside"):
        field.recompute(np.array([2]))
    np.testing.assert_array_equal(field.distance, distance)  # refused: nothing written
    given = FlowField.given(field.goals_xz, distance, heading, field.x0, field.z0, field.cell)
    with pytest.raises(InvalidValueError, match="outright"):
        given.recompute(np.array([0]))


@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.int64])
def test_weighted_cost_is_numpys_product_and_its_bounds(dtype):
    """The one-pass product of cost and factor is numpy's (cost * factor).astype(float32) bit for bit, for any
    factor dtype, with cost_bounds' answer over the walkable cells and the factor's >= 1 check (NaN fails)."""
    rng = np.random.default_rng(7)
    for nz, nx in ((1, 1), (33, 5), (70, 41), (0, 4)):
        walkable = rng.random((nz, nx)) < 0.6
        cost = (1.0 + 3.0 * rng.random((nz, nx))).astype(np.float32)
        factor = (1.0 + 5.0 * rng.random((nz, nx))).astype(dtype)
        out = np.empty_like(cost)
        lo, hi, ok, raised = weighted_cost(walkable, cost, factor, out)
        want = (cost * factor).astype(np.float32)
        np.testing.assert_array_equal(out, want)
        assert (lo, hi, ok) == cost_bounds(walkable, want) and raised
        if nz and dtype is not np.int64:
            factor[nz - 1, nx - 1] = np.nan
            cost[0, 0], walkable[0, 0] = np.inf, True
            lo, hi, ok, raised = weighted_cost(walkable, cost, factor, out)
            assert not ok and not raised


def test_a_crowd_in_the_short_street_sends_the_field_round_the_long_one():
    # a block between two streets to a goal east of it: the north street (3 m) short, the south one (6 m) longer
    footprints = [box(-10.0, -3.0, 10.0, 3.0), box(-10.0, 6.0, 10.0, 40.0), box(-10.0, -40.0, 10.0, -9.0)]
    xs, zs = np.meshgrid(np.arange(-8.0, 8.0, 0.62), np.arange(3.4, 5.8, 0.62))
    jam = np.c_[xs.ravel(), np.zeros(xs.size), zs.ravel()]  # people standing in the north street

    def run(settings):
        world, plugin = field_world(footprints, [-20, -12, 20, 12], [(15.0, 4.5)], capacity=len(jam),
                                    settings=settings)
        field = world.resource(FlowField)
        static = field.distance.copy()
        plugin.place(world, jam, radius=0.3)
        world.agents["speed"] = 0.0
        for _ in range(int(settings.reroute * 30) + 1):  # every goal recomputed at least once
            world.step(1 / 30)
        i, j = int((0.0 - field.z0) / field.cell), int((-12.0 - field.x0) / field.cell)  # west of the block
        return static, field, field.heading[0, i, j]

    static, field, heading = run(NavigationSettings())
    assert math.cos(heading) < -0.5, heading  # south, round the long way
    assert (field.distance[0][np.isfinite(static[0])] >= static[0][np.isfinite(static[0])]).all()
    static, field, heading = run(NavigationSettings(congestion=0.0))
    assert math.cos(heading) > 0.5, heading  # north, the short way: congestion 0 keeps the static fields
    np.testing.assert_array_equal(field.distance, static)


def test_a_field_batch_in_slices_is_the_recomputed_field_bit_for_bit():
    """FieldBatch spreads FlowField.recompute over budgets of any size (one unit, a few, the whole): the same
    distances and headings bit for bit, nothing written before publish, a budget of 0 doing nothing, its scratch
    taken over by the next batch, an empty batch done at once, and publishing an unfinished batch refused."""
    from systems.goals import FieldBatch

    footprints = [box(-2.0, -8.0, 2.0, 3.0), box(5.0, -2.0, 9.0, 9.0)]
    world, _ = field_world(footprints, [-10, -10, 12, 12], [(-6.0, 0.0), (10.0, -6.0), (0.0, 8.0)])
    field = world.resource(FlowField)
    rng = np.random.default_rng(5)
    factor = rng.uniform(1.0, 40.0, field.cost.shape).astype(np.float32)
    goals = np.array([2, 0])
    want = field.distance.copy(), field.way.copy()
    field.recompute(goals, factor)
    want_d, want_w = field.distance.copy(), field.way.copy()
    assert not np.array_equal(want_w, want[1]), "the factor changes some ways"
    field.distance[...], field.way[...] = want  # back to the built fields
    previous = None
    for budget in (1, 7, 1000, 10 ** 9):
        batch = FieldBatch(field, goals, factor, reuse=previous)
        assert not batch.advance(0) and batch.state[:, 2].max() == 0
        with pytest.raises(InvalidValueError, match="only when done"):
            batch.publish()
        calls = 0
        while not batch.advance(budget):
            calls += 1
            np.testing.assert_array_equal(field.distance, want[0])  # the field untouched until publish
        assert calls <= batch.work // budget + 1
        batch.publish()
        np.testing.assert_array_equal(field.distance, want_d)
        np.testing.assert_array_equal(field.way, want_w)
        field.distance[...], field.way[...] = want
        if previous is not None:
            assert batch.dist is previous.dist  # the scratch taken over
        previous = batch
    empty = FieldBatch(field, np.zeros(0, np.int64), factor)
    assert empty.done and empty.advance(5)
    empty.publish()
    with pytest.raises(InvalidValueError, match="outside"):
        FieldBatch(field, np.array([3]), factor)
    for cells in ([[0, 0], [-1, 3], [2, 2]], [[0, 0], [1, 1], [2, 10 ** 6]], [[0, 0]]):  # by hand, off the grid
        with pytest.raises(InvalidValueError, match="goal cells"):
            FieldBatch(dataclasses.replace(field, cells=np.array(cells)), goals)
        with pytest.raises(InvalidValueError, match="goal cells"):
            dataclasses.replace(field, cells=np.array(cells)).recompute(goals)
    for shapes in ({"cost": field.cost[:-1]}, {"blocked": field.blocked[:, :-1]},
                   {"distance": field.distance[:, :-1], "way": field.way[:, :-1]}):  # by hand: never a kernel
        with pytest.raises(InvalidValueError, match="like its walkable mask"):
            FieldBatch(dataclasses.replace(field, **shapes), goals)
        with pytest.raises(InvalidValueError, match="like its walkable mask"):
            dataclasses.replace(field, **shapes).recompute(goals)
    for parts in ({"distance": field.distance[:, :-1]}, {"way": field.way[:1]}, {"way": field.way.astype(np.int8)},
                  {"headings": field.headings.astype(np.float64)}):  # refused when made: no kernel reads past them
        with pytest.raises(InvalidValueError, match="distances and ways must be|ways must be unsigned"):
            dataclasses.replace(field, **parts)
    for parts in ({"way": field.way.astype(np.uint16)}, {"headings": field.headings[:8]}):  # not move codes
        with pytest.raises(InvalidValueError, match="uint8 into WAY_HEADINGS"):
            dataclasses.replace(field, **parts).recompute(goals)
        with pytest.raises(InvalidValueError, match="uint8 into WAY_HEADINGS"):
            FieldBatch(dataclasses.replace(field, **parts), goals)
    for bad in (np.nan, -1.0, 0.0, np.inf):  # a static cost of its own (a field built by hand): never a Dijkstra
        broken = dataclasses.replace(field, cost=field.cost.copy())
        broken.cost[field.walkable.nonzero()[0][0], field.walkable.nonzero()[1][0]] = bad
        with pytest.raises(InvalidValueError, match="positive and finite"):
            FieldBatch(broken, goals)
        with pytest.raises(InvalidValueError, match="positive and finite"):
            broken.recompute(goals)


def spread_run(settings, steps, dts=None, speed=0.0):
    """The short street's jam (standing still, or walking at ``speed``) routed with ``settings``: the field after
    each of ``steps`` steps."""
    footprints = [box(-10.0, -3.0, 10.0, 3.0), box(-10.0, 6.0, 10.0, 40.0), box(-10.0, -40.0, 10.0, -9.0)]
    xs, zs = np.meshgrid(np.arange(-8.0, 8.0, 0.62), np.arange(3.4, 5.8, 0.62))
    jam = np.c_[xs.ravel(), np.zeros(xs.size), zs.ravel()]
    world, plugin = field_world(footprints, [-20, -12, 20, 12], [(15.0, 4.5), (-15.0, -6.0), (-15.0, 10.0)],
                                capacity=len(jam), settings=settings)
    field = world.resource(FlowField)
    plugin.place(world, jam, radius=0.3)
    world.agents["speed"] = speed
    seen = [field.distance.copy()]
    for dt in (dts if dts is not None else [1 / 30] * steps):
        world.step(dt)
        seen.append(field.distance.copy())
    return field, seen


def test_spread_rerouting_publishes_the_at_once_fields_a_batch_later_and_never_half_made():
    """With rerouting "spread" a batch's fields come into use together, within the time until the next batch is
    due; for a crowd standing still they are the at-once fields bit for bit. A step of dt 0 does no work on a
    batch; a step as long as a batch's span finishes it at once; a bad mode is refused by name."""
    settings = NavigationSettings(reroute=1.0, reroute_batch=1)  # a goal every 1/3 s
    steps = 61
    at_once, seen_at_once = spread_run(settings, steps)
    spread, seen = spread_run(dataclasses.replace(settings, rerouting="spread"), steps)
    changes = [t for t in range(1, len(seen)) if not np.array_equal(seen[t], seen[t - 1])]
    changes_at_once = [t for t in range(1, len(seen)) if not np.array_equal(seen_at_once[t], seen_at_once[t - 1])]
    assert changes_at_once == [10, 20, 30]  # each goal on the step it is due (a third of a second), then the same
    assert len(changes) == 3
    for a, b in zip(changes, changes_at_once):
        np.testing.assert_array_equal(seen[a], seen_at_once[b])  # whole fields, the at-once ones
        assert 0 < a - b < 10  # published before the next batch is due (10 steps on), after its own due step
    walking, walking_at_once = (spread_run(dataclasses.replace(settings, rerouting=mode), 20, speed=1.3)[1]
                                for mode in ("spread", "at_once"))
    assert not np.array_equal(walking_at_once[10], seen_at_once[10])  # walking, the crowd was elsewhere by then
    # a walking crowd, counted on the step the first batch was due (the runs differ only after): the at-once fields
    assert any(np.array_equal(walking[t], walking_at_once[10]) for t in range(11, 20))
    _, paused = spread_run(dataclasses.replace(settings, rerouting="spread"), 0, [1 / 30] * 10 + [0.0] * 30)
    assert all(np.array_equal(paused[t], paused[10]) for t in range(10, 41))  # dt 0: no work, nothing published
    _, long = spread_run(dataclasses.replace(settings, rerouting="spread", max_dt=0.5), 0, [0.34])
    np.testing.assert_array_equal(long[1][0], seen_at_once[10][0])  # a step of the whole span: done in it
    with pytest.raises(InvalidValueError, match="rerouting must be 'at_once' or 'spread'"):
        NavigationSettings(rerouting="later")
