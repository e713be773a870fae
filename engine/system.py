"""Systems: esper processors with declared phase, order and data access.

A system is one ``esper.Processor`` subclass (esper keys processors by
class, so a world holds at most one instance of each). It declares

- ``phase``: coarse stage of the step (:class:`Phase`);
- ``after``: systems it must run after (ordering only; absent ones are
  ignored);
- ``reads`` / ``writes``: agent column names it touches;
- ``needs``: resource types without which it is dormant;
- ``changes_population``: whether it may spawn or despawn agents;

and implements ``run(dt)``. ``run_if()`` is a cheap read-only test; when it
returns False the system is skipped for that step.
"""

from __future__ import annotations

import abc
from enum import IntEnum
from typing import TYPE_CHECKING, ClassVar

import esper

if TYPE_CHECKING:
    from engine.world import World


class Phase(IntEnum):
    """Stages of one step, run in this order."""

    INPUT = 0
    SIMULATE = 1
    SAMPLE = 2
    VISIBILITY = 3
    DRAW = 4


class System(esper.Processor, abc.ABC):
    """Base class of every engine system; subclass and implement :meth:`run`."""

    phase: ClassVar[Phase] = Phase.SIMULATE
    after: ClassVar[tuple[type[System], ...]] = ()
    reads: ClassVar[tuple[str, ...]] = ()
    writes: ClassVar[tuple[str, ...]] = ()
    needs: ClassVar[tuple[type, ...]] = ()
    changes_population: ClassVar[bool] = False

    world: World

    @classmethod
    def label(cls) -> str:
        """Name used in timing tables and errors."""
        return cls.__name__

    def setup(self, world: World) -> None:
        """Called once when the system is scheduled (warm up kernels here)."""

    def run_if(self) -> bool:
        """Cheap, read-only condition; False skips this step."""
        return True

    @abc.abstractmethod
    def run(self, dt: float) -> None:
        """Advance this system by ``dt`` seconds."""

    def process(self, dt: float) -> None:
        """esper entry point: the world times, guards and runs the system."""
        self.world._execute(self, dt)
