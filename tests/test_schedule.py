"""Ordering across and within phases, cycles, unknown columns, dormancy."""

from __future__ import annotations

from dataclasses import dataclass, field

import esper
import numpy as np
import pytest

from engine import Phase, ScheduleError, ScheduleWarning, System, UnknownColumnError, optional


def make_system(name, phase=Phase.SIMULATE, after=(), reads=(), writes=(), needs=(), log=None):
    def run(self, dt):
        log.append(name)

    return type(name, (System,), {"phase": phase, "after": after, "reads": reads, "writes": writes,
                                  "needs": needs, "run": run})


def names(world):
    return [s.label() for s in world.active_systems]


def test_phases_order_before_declaration_order(world):
    log = []
    draw = make_system("Draw", Phase.DRAW, log=log)
    sim = make_system("Sim", Phase.SIMULATE, log=log)
    inp = make_system("Input", Phase.INPUT, log=log)
    vis = make_system("Vis", Phase.VISIBILITY, log=log)
    sample = make_system("Sample", Phase.SAMPLE, log=log)
    for cls in (draw, sim, inp, vis, sample):
        world.add_system(cls())
    world.step(0.1)
    assert log == ["Input", "Sim", "Sample", "Vis", "Draw"]
    priorities = [p.priority for p in world.active_systems]
    assert priorities == sorted(priorities, reverse=True)


def test_within_phase_declaration_order_then_after_edges(world):
    log = []
    a = make_system("A", log=log)
    b = make_system("B", log=log)
    c = make_system("C", after=(a,), log=log)
    d = make_system("D", log=log)
    b.after = (c,)
    for cls in (b, a, d, c):
        world.add_system(cls())
    world.step(0.0)
    assert log == ["A", "D", "C", "B"]
    assert names(world) == log


def test_after_a_system_in_an_earlier_phase_is_allowed_later_is_rejected(world):
    log = []
    early = make_system("Early", Phase.INPUT, log=log)
    late = make_system("Late", Phase.DRAW, log=log)
    ok = make_system("Ok", Phase.SIMULATE, after=(early,), log=log)
    bad = make_system("Bad", Phase.SIMULATE, after=(late,), log=log)
    world.add_system(ok())
    world.add_system(early())
    world.step(0.0)
    assert log == ["Early", "Ok"]
    world.add_system(late())
    world.add_system(bad())
    with pytest.raises(ScheduleError, match="Bad.*Late.*later phase DRAW"):
        world.finalize()


def test_cycle_is_rejected_with_its_members_named(world):
    a = make_system("A")
    b = make_system("B", after=(a,))
    c = make_system("C", after=(b,))
    a.after = (c,)
    free = make_system("Free")
    for cls in (free, a, b, c):
        world.add_system(cls())
    with pytest.raises(ScheduleError, match="cycle") as info:
        world.finalize()
    message = str(info.value)
    assert all(n in message for n in ("A", "B", "C")) and "Free" not in message


def test_self_dependency_is_rejected(world):
    a = make_system("Selfish")
    a.after = (a,)
    world.add_system(a())
    with pytest.raises(ScheduleError, match="after itself"):
        world.finalize()


def test_unknown_columns_are_named(world):
    world.add_system(make_system("Reader", reads=("position", "velocity"))())
    with pytest.raises(UnknownColumnError, match=r"Reader reads unknown columns \['velocity'\]"):
        world.finalize()


def test_unknown_written_column_is_named(world):
    world.add_system(make_system("Writer", writes=("ghost",))())
    with pytest.raises(UnknownColumnError, match=r"Writer writes unknown columns \['ghost'\]"):
        world.step(0.1)


def test_dormant_system_never_runs_and_is_reported(world):
    class Lights:
        pass

    log = []
    lighting, always = make_system("Lighting", Phase.SAMPLE, needs=(Lights,), log=log), make_system("Always", log=log)
    world.add_system(lighting())
    world.add_system(always())
    for _ in range(3):
        world.step(0.1)
    assert log == ["Always"] * 3
    assert world.dormant == {"Lighting": ("Lights",)}
    esper.switch_world(world.name)
    assert esper.get_processor(lighting) is None and esper.get_processor(always) is not None
    world.insert(Lights())
    world.step(0.1)
    assert log[-2:] == ["Always", "Lighting"] and world.dormant == {}
    world.remove(Lights)
    world.step(0.1)
    assert log[-1] == "Always" and "Lighting" in world.dormant


def test_run_if_false_skips_the_system(world):
    log = []
    gated = make_system("Gated", log=log)
    gated.run_if = lambda self: self.world.frame % 2 == 1
    world.add_system(gated())
    for _ in range(4):
        world.step(0.1)
    assert log == ["Gated", "Gated"]
    assert world.runs["Gated"] == 2


def test_one_instance_per_system_class(world):
    cls = make_system("Once")
    world.add_system(cls())
    with pytest.raises(ScheduleError, match="already has a Once"):
        world.add_system(cls())


def test_before_orders_a_system_ahead_of_its_target(world):
    log = []
    a = make_system("A", log=log)
    b = make_system("B", log=log)
    b.before = (a,)
    for cls in (a, b):
        world.add_system(cls())
    world.step(0.0)
    assert log == ["B", "A"]


def test_targets_by_name_and_chains_order_without_imports(world):
    log = []
    first, second, third = (make_system(n, log=log) for n in ("First", "Second", "Third"))
    late = make_system("Late", log=log)
    late.after = ("First",)  # by name: no import of the target's class
    world.add_system(late())
    world.add_chain(third(), second(), first())
    world.step(0.0)
    assert log == ["Third", "Second", "First", "Late"]


def test_an_absent_required_target_is_an_error_at_finalise(world):
    lonely = make_system("Lonely")
    lonely.after = ("Missing",)
    world.add_system(lonely())
    with pytest.raises(ScheduleError, match="Lonely is declared after Missing, which is not in the world"):
        world.finalize()


def test_an_absent_optional_target_is_a_warning_and_a_note(world):
    log = []
    relaxed = make_system("Relaxed", log=log)
    relaxed.before = (optional("Missing"),)
    world.add_system(relaxed())
    with pytest.warns(ScheduleWarning, match="Relaxed is declared before Missing"):
        world.step(0.0)
    assert log == ["Relaxed"] and world.schedule_notes == ["Relaxed is declared before Missing, which is not in the world"]


def test_columns_as_objects_and_optional_reads(world):
    from components import POSITION, Column

    tint = Column("tint", np.float32, (3,), 1.0, "RGB")
    reader = make_system("Reader", reads=(POSITION, optional(tint)), writes=(POSITION,))
    world.add_system(reader())
    world.finalize()  # the optional column is absent: no error
    assert reader.read_names() == ("position", "tint") and reader.write_names() == ("position",)
    strict = make_system("Strict", reads=(tint,))
    world.add_system(strict())
    with pytest.raises(UnknownColumnError, match=r"Strict reads unknown columns \['tint'\]"):
        world.finalize()


def test_writing_a_read_only_resource_is_caught_by_the_guard(world):
    from engine.errors import WriteGuardError
    from engine.testing import step_guarded

    @dataclass
    class Budget:
        left: float = 10.0
        history: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def spend(self, dt):
        self.world.resource(Budget).history[0] += 1.0

    honest = type("Honest", (System,), {"needs_mut": (Budget,), "run": spend})
    sneaky = type("Sneaky", (System,), {"needs": (Budget,), "run": spend})
    world.insert(Budget())
    world.add_system(honest())
    step_guarded(world, 0.1)
    assert world.resource(Budget).history[0] == 1.0
    world.add_system(sneaky())
    with pytest.raises(WriteGuardError, match="Sneaky changed the resource Budget, which it declares in needs"):
        step_guarded(world, 0.1)


def test_needs_mut_alone_makes_a_system_dormant_without_its_resource(world):
    class Grid:
        pass

    world.add_system(type("Writer", (System,), {"needs_mut": (Grid,), "run": lambda self, dt: None})())
    world.step(0.0)
    assert world.dormant == {"Writer": ("Grid",)}
