"""Systems: esper processors with declared phase, order and data access.

A system is one ``esper.Processor`` subclass (esper keys processors by
class, so a world holds at most one instance of each). It declares

- ``phase``: coarse stage of the step (:class:`Phase`);
- ``after`` / ``before``: systems it must run after / before, inside its
  phase. An entry is a system class or its name (so a plugin can order
  itself against a system it does not import). A target that is not in the
  world is an error at finalise, unless wrapped in :func:`optional`, which
  only warns (:class:`~engine.errors.ScheduleWarning`) and records it in
  ``World.schedule_notes``;
- ``reads`` / ``writes``: agent columns it touches, as names or
  :class:`~components.Column` objects; :func:`optional` marks a read of a
  column that is used only when some plugin declared it;
- ``needs``: resource types it reads; ``needs_mut``: resource types it
  writes. Without any of them the system is dormant. With the write guard
  on, a change to a ``needs`` resource is an error;
- ``changes_population``: whether it may spawn or despawn agents;

and implements ``run(dt)``. ``run_if()`` is a cheap read-only test; when it
returns False the system is skipped for that step.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from enum import IntEnum
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, ClassVar, Mapping

import esper

from components.column import Column

if TYPE_CHECKING:
    from engine.world import World


class Phase(IntEnum):
    """Stages of one step, run in this order."""

    INPUT = 0
    SIMULATE = 1
    SAMPLE = 2
    VISIBILITY = 3
    DRAW = 4


@dataclass(frozen=True)
class Optional:
    """An ordering target or a column read that may be absent (see the module docstring)."""

    target: Any


def optional(target: Any) -> Optional:
    """Mark an ``after``/``before`` target or a ``reads`` column as optional."""
    return Optional(target)


def target_name(target: Any) -> str:
    """The system or column name an access or ordering entry refers to."""
    if isinstance(target, Optional):
        target = target.target
    if isinstance(target, Column):
        return target.name
    if isinstance(target, type) and issubclass(target, System):
        return target.label()
    if isinstance(target, str):
        return target
    raise TypeError(f"{target!r} is not a system class, a system name or a column")


def is_optional(target: Any) -> bool:
    return isinstance(target, Optional)


class System(esper.Processor, abc.ABC):
    """Base class of every engine system; subclass and implement :meth:`run`."""

    phase: ClassVar[Phase] = Phase.SIMULATE
    after: ClassVar[tuple] = ()
    before: ClassVar[tuple] = ()
    reads: ClassVar[tuple] = ()
    writes: ClassVar[tuple] = ()
    needs: ClassVar[tuple[type, ...]] = ()
    needs_mut: ClassVar[tuple[type, ...]] = ()
    changes_population: ClassVar[bool] = False
    #: ms of the named parts of the last run, for a system that times its parts (a new mapping each run; the
    #: benchmarks print them beside the system's own time); empty for the others
    parts: Mapping[str, float] = MappingProxyType({})

    world: World

    @classmethod
    def label(cls) -> str:
        """Name used in timing tables, ordering by name and errors."""
        return cls.__name__

    @classmethod
    def read_names(cls) -> tuple[str, ...]:
        """Names of the columns read (optional ones included)."""
        return tuple(target_name(c) for c in cls.reads)

    @classmethod
    def write_names(cls) -> tuple[str, ...]:
        return tuple(target_name(c) for c in cls.writes)

    @classmethod
    def resources(cls) -> tuple[type, ...]:
        """Every resource type the system needs, read or written."""
        return (*cls.needs, *cls.needs_mut)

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
