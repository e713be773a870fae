"""World: determinism, write guard, plugins from outside, dt and input validation, snapshots."""

from __future__ import annotations

import esper
import numpy as np
import pytest

from components import Column
from engine import InvalidValueError, MissingResourceError, Phase, System, World, WriteGuardError, load_plugin
from engine.testing import step_guarded
from systems.random_walk import Arena, RandomWalk, RandomWalkPlugin
from tests.outside.crowd_mood import MoodDecay, MoodPlugin, MoodSettings


def walking_world(seed: int, n: int = 500) -> World:
    world = World(seed=seed)
    plugin = RandomWalkPlugin(Arena(-20, 20, -10, 10), turn_rate=2.0)
    world.add_plugin(plugin)
    plugin.spawn(world, n)
    return world


def test_same_seed_same_state_after_1000_steps():
    a, b, c = walking_world(7), walking_world(7), walking_world(8)
    try:
        for _ in range(1000):
            a.step(1 / 30)
            b.step(1 / 30)
            c.step(1 / 30)
        assert a.state_hash() == b.state_hash()
        assert a.state_hash() != c.state_hash()
        pos = a.agents["position"]
        assert np.isfinite(pos).all()
        assert (pos[:, 0] >= -20).all() and (pos[:, 0] <= 20).all()
        assert (pos[:, 2] >= -10).all() and (pos[:, 2] <= 10).all()
    finally:
        for w in (a, b, c):
            w.close()


def test_write_guard_accepts_declared_writes():
    world = walking_world(1, 50)
    world.add_plugin(MoodPlugin())
    step_guarded(world, 0.1, steps=3)
    assert world.frame == 3
    world.close()


def test_write_guard_names_system_and_column(world):
    class Sneaky(System):
        reads = ("position",)
        writes = ("position",)

        def run(self, dt):
            self.world.agents["heading"] += 1.0

    world.spawn(4)
    world.add_system(Sneaky())
    with pytest.raises(WriteGuardError, match="Sneaky changed column 'heading'"):
        step_guarded(world, 0.1)
    assert world.guard_writes is False


def test_write_guard_catches_undeclared_population_change(world):
    class Spawner(System):
        def run(self, dt):
            self.world.spawn(1)

    world.add_system(Spawner())
    with pytest.raises(WriteGuardError, match="population"):
        step_guarded(world, 0.1)


def test_write_guard_follows_ids_across_despawn(world):
    class Culler(System):
        changes_population = True

        def run(self, dt):
            self.world.despawn(self.world.agents.ids[:1])

    world.spawn(5, heading=np.arange(5))
    world.add_system(Culler())
    step_guarded(world, 0.1, steps=2)
    assert world.agents.count == 3


def test_plugin_from_outside_adds_column_resource_and_system_in_place():
    world = walking_world(3, 10)
    world.add_plugin(load_plugin("tests.outside.crowd_mood:MoodPlugin", decay_per_s=np.log(2)))
    world.spawn(2)
    world.step(1.0)
    assert "mood" in world.agents
    assert world.resource(MoodSettings).decay_per_s == pytest.approx(np.log(2))
    np.testing.assert_allclose(world.agents["mood"], 0.5, rtol=1e-6)
    assert [s.label() for s in world.active_systems] == ["RandomWalk", "MoodDecay"]
    assert isinstance(world.system(MoodDecay), MoodDecay)
    world.close()


@pytest.mark.parametrize("spec", ["no_colon", "tests.outside.nothing_here:X", "tests.outside.crowd_mood:Nope",
                                  "tests.outside.crowd_mood:MOOD"])
def test_bad_plugin_specs_are_explained(spec):
    with pytest.raises(InvalidValueError, match="plugin"):
        load_plugin(spec)


def test_columns_cannot_be_declared_after_finalize(world):
    world.finalize()
    with pytest.raises(InvalidValueError, match="after the world was finalised"):
        world.declare(Column("late", np.float32))


@pytest.mark.parametrize("dt", [float("nan"), -0.1, float("inf"), "fast", None])
def test_bad_dt_rejected_and_world_unchanged(dt):
    world = walking_world(2, 20)
    world.step(0.1)
    before, clock = world.state_hash(), (world.time, world.frame)
    with pytest.raises(InvalidValueError, match="dt"):
        world.step(dt)
    assert world.state_hash() == before and (world.time, world.frame) == clock
    world.close()


def test_zero_dt_changes_nothing_but_the_frame_count():
    world = walking_world(2, 20)
    before = world.state_hash()
    world.step(0.0)
    assert world.state_hash() == before and world.frame == 1 and world.time == 0.0
    world.close()


def test_bad_world_arguments():
    with pytest.raises(InvalidValueError, match="capacity"):
        World(capacity=-5)
    with pytest.raises(InvalidValueError, match="seed"):
        World(seed=-1)
    with pytest.raises(InvalidValueError, match="arena"):
        Arena(0, 0, 0, 1)


def test_resources_are_typed(world):
    with pytest.raises(MissingResourceError, match="Arena"):
        world.resource(Arena)
    world.insert(Arena())
    assert world.has(Arena) and world.resource(Arena).x_max == 50
    with pytest.raises(InvalidValueError, match="instance"):
        world.insert(Arena)


def test_worlds_coexist_and_close_deletes_their_esper_context():
    a, b = walking_world(1, 10), World(seed=1)
    b.add_system(RandomWalk())
    b.insert(Arena())
    b.declare(Column("speed", np.float32, (), 1.3))
    a.step(0.1)
    b.step(0.1)
    assert a.name != b.name and {a.name, b.name} <= set(esper.list_worlds())
    assert b.agents.count == 0
    a.close()
    assert a.name not in esper.list_worlds()
    b.step(0.1)
    with pytest.raises(InvalidValueError, match="closed"):
        a.step(0.1)
    b.close()


def test_world_snapshot_resumes_identically(tmp_path):
    world = walking_world(5, 100)
    for _ in range(10):
        world.step(0.05)
    path = tmp_path / "world.npz"
    world.save(path)
    for _ in range(10):
        world.step(0.05)
    expected = world.state_hash()
    resumed = walking_world(99, 3)
    resumed.load(path)
    assert resumed.time == pytest.approx(0.5) and resumed.frame == 10
    for _ in range(10):
        resumed.step(0.05)
    assert resumed.state_hash() == expected
    world.close()
    resumed.close()


def test_timings_cover_every_active_system_each_step():
    world = walking_world(4, 100)
    world.add_plugin(MoodPlugin())
    world.step(0.1)
    assert set(world.timings) == {"RandomWalk", "MoodDecay"}
    assert all(ms >= 0 for ms in world.timings.values())
    world.close()


def test_empty_crowd_steps(world):
    world.add_plugin(RandomWalkPlugin())
    world.step(0.1)
    assert world.agents.count == 0 and world.timings == {"RandomWalk": 0.0}


def test_phase_names_are_stable():
    assert [p.name for p in Phase] == ["INPUT", "SIMULATE", "SAMPLE", "VISIBILITY", "DRAW"]


def test_a_small_crowd_steps_on_one_thread_and_the_thread_count_comes_back():
    """Below ``parallel_from`` agents a step runs its systems (and so their numba kernels) on one thread; from it
    on, on the threads set before; after the step, and after a step that fails, numba's count is as before. A
    negative, fractional or boolean ``parallel_from`` is refused."""
    import numba

    from engine.threads import PARALLEL_FROM, step_threads, threads_for

    seen = []

    class Threads(System):
        phase = Phase.SIMULATE

        def run_if(self) -> bool:
            return True

        def run(self, dt: float) -> None:
            seen.append(numba.get_num_threads())
            if dt > 1.0:
                raise RuntimeError("a failing step")

    before = numba.get_num_threads()
    for parallel_from, want in ((PARALLEL_FROM, 1), (0, before), (3, before)):
        world = World(seed=0, capacity=8, parallel_from=parallel_from)
        world.add_system(Threads())
        world.spawn(5)
        seen.clear()
        world.step(1 / 30)
        with pytest.raises(RuntimeError, match="a failing step"):
            world.step(2.0)
        assert seen == [want, want] and numba.get_num_threads() == before
        world.close()
    with step_threads(0, 1) as threads:  # an empty crowd: one thread
        assert threads == 1 == numba.get_num_threads()
    assert threads_for(3, 4) == 1 and threads_for(4, 4) == before, "the count the benchmarks report, as stepped"
    assert numba.get_num_threads() == before
    for bad in (-1, 2.5, True, "many"):
        with pytest.raises(InvalidValueError, match="parallel_from"):
            World(parallel_from=bad)
