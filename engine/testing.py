"""Helpers for tests of systems: the write guard and state comparison."""

from __future__ import annotations

from engine.world import World


def step_guarded(world: World, dt: float, steps: int = 1) -> None:
    """Step ``world`` with the write guard on.

    Every system is checked after its own run: a change to a column it does
    not list in ``writes``, or to the population without
    ``changes_population``, raises :class:`~engine.errors.WriteGuardError`
    naming the system and the column.
    """
    previous = world.guard_writes
    world.guard_writes = True
    try:
        for _ in range(steps):
            world.step(dt)
    finally:
        world.guard_writes = previous
