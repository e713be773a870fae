"""The world: agent store, typed resources, plugins and the scheduled step.

One :class:`World` owns one named esper world (created with it, deleted by
:meth:`World.close`), so several worlds live side by side in one process.
Systems are added directly or by plugins; :meth:`World.finalize` orders
them (phase, ``after``, declaration order), turns the order into esper
priorities, checks every declared column, and leaves dormant the systems
whose ``needs`` are absent. :meth:`World.step` validates ``dt``, runs esper
and records per-system milliseconds.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import time
import warnings
from collections.abc import Iterable
from typing import Any, Protocol, TypeVar

import esper
import numpy as np

from components.agent import CORE_COLUMNS
from components.column import Column
from engine.errors import (EngineError, InvalidValueError, MissingResourceError, NonFiniteError, PluginError,
                           ScheduleError, ScheduleWarning, SnapshotError, WriteGuardError)
from engine.guard import fingerprint
from engine.schedule import check_columns, order_systems
from engine.store import AgentStore, load_npz, save_npz
from engine.system import Phase, System
from engine.threads import PARALLEL_FROM, step_threads
from engine.undo import StepUndo

R = TypeVar("R")

_world_numbers = itertools.count()


class Plugin(Protocol):
    """Anything with ``build(world)``: inserts resources, declares columns, adds systems."""

    def build(self, world: World) -> None: ...


class World:
    """A simulation: agents as columns, resources by type, systems in phases.

    Parameters
    ----------
    seed : int
        Seed of :attr:`rng`, the one random generator all systems use.
    capacity : int
        Agent rows allocated up front; grows on demand in :meth:`spawn`.
    columns : iterable of Column
        Extra columns beside :data:`components.CORE_COLUMNS`.
    rollback : bool
        Undo a step that fails (an exception, or non-finite positions after
        SIMULATE): the agents go back to their state before the step (see
        :mod:`engine.undo`; costs a copy of the written columns per step).
    parallel_from : int
        Agents from which a step runs its numba kernels on all of numba's
        threads; a smaller crowd steps on one (waking the others costs it
        more than they save: :mod:`engine.threads`). 0: always all.
    """

    def __init__(self, seed: int = 0, capacity: int = 1024, columns: Iterable[Column] = (),
                 rollback: bool = True, parallel_from: int = PARALLEL_FROM) -> None:
        for name, value in (("seed", seed), ("parallel_from", parallel_from)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
                raise InvalidValueError(f"{name} must be a non-negative integer, got {value!r}")
        self.parallel_from = int(parallel_from)
        self.agents = AgentStore((*CORE_COLUMNS, *columns), capacity)
        self.rng = np.random.default_rng(int(seed))
        self.seed = int(seed)
        self.time = 0.0
        self.frame = 0
        self.guard_writes = False
        self.rollback = bool(rollback)
        self._undo: StepUndo | None = None  # the log of the step in progress
        self._undo_log: StepUndo | None = None  # kept between steps for its buffers
        self._ready: set[int] = set()  # ids of systems whose setup succeeded
        self._last_simulate: System | None = None
        self.name = f"throng-world-{next(_world_numbers)}"
        self._resources: dict[type, Any] = {}
        self._systems: list[System] = []
        self._chains: list[tuple[str, str]] = []
        self.schedule_notes: list[str] = []
        self._plugins: list[object] = []
        self._active: list[System] = []
        self._dormant: dict[str, tuple[str, ...]] = {}
        self._dirty = True
        self._finalized = False
        self._closed = False
        self.timings: dict[str, float] = {}
        self.total_ms: dict[str, float] = {}
        self.runs: dict[str, int] = {}
        esper.switch_world(self.name)

    # -- lifecycle ------------------------------------------------------
    def close(self) -> None:
        """Delete this world's esper context and release what its resources hold (every resource with a
        ``release()``: GL textures, buffers and programs, which a shared GL context would otherwise keep until
        it ends); the world cannot step after this."""
        if self._closed:
            return
        self._closed = True
        released: set[int] = set()
        for resource in list(self._resources.values()):
            release = getattr(resource, "release", None)
            if callable(release) and id(resource) not in released:
                released.add(id(resource))
                release()
        if esper.current_world == self.name:
            esper.switch_world("default")
        if self.name in esper.list_worlds():
            esper.delete_world(self.name)

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown: esper may already be gone
            pass

    # -- schema and agents ----------------------------------------------
    def declare(self, *columns: Column) -> None:
        """Declare extra agent columns (before :meth:`finalize`)."""
        for column in columns:
            self.agents.declare(column)

    def spawn(self, n: int, **values: object) -> np.ndarray:
        """Spawn ``n`` agents (see :meth:`AgentStore.spawn`); return their ids."""
        return self.agents.spawn(n, **values)

    def despawn(self, ids: object) -> None:
        """Remove agents by id (see :meth:`AgentStore.despawn`)."""
        self.agents.despawn(ids)

    # -- resources ------------------------------------------------------
    def insert(self, resource: object) -> None:
        """Hold ``resource``, keyed by its type (replacing one of that type)."""
        if isinstance(resource, type):
            raise InvalidValueError(f"insert expects a resource instance, got the class {resource.__name__}")
        if type(resource) not in self._resources:
            self._dirty = True
        self._resources[type(resource)] = resource

    def resource(self, kind: type[R]) -> R:
        """The resource of type ``kind``; raises :class:`MissingResourceError`."""
        try:
            return self._resources[kind]
        except KeyError:
            raise MissingResourceError(f"the world holds no {kind.__name__} resource") from None

    def has(self, kind: type) -> bool:
        """Whether a resource of type ``kind`` is held."""
        return kind in self._resources

    def remove(self, kind: type) -> None:
        """Drop the resource of type ``kind`` (systems needing it go dormant)."""
        if self._resources.pop(kind, None) is not None:
            self._dirty = True

    # -- systems and plugins --------------------------------------------
    def add_plugin(self, plugin: Plugin) -> None:
        """Let ``plugin`` build itself into this world; if it fails, the world is as before the call.

        An engine error from the plugin passes through; any other exception
        becomes a :class:`~engine.errors.PluginError` naming the plugin.
        """
        build = getattr(plugin, "build", None)
        if not callable(build):
            raise InvalidValueError(f"plugin {plugin!r} has no build(world) method")
        saved = (dict(self._resources), list(self._systems), list(self._chains), set(self.agents.schema),
                 self._dirty)
        try:
            build(self)
        except Exception as exc:
            self._resources, self._systems, self._chains = saved[0], saved[1], saved[2]
            self.agents.drop_columns(set(self.agents.schema) - saved[3])
            self._dirty = saved[4] or self._dirty
            if isinstance(exc, EngineError):
                raise
            raise PluginError(f"plugin {type(plugin).__name__} failed to build: {type(exc).__name__}: {exc}") from exc
        self._plugins.append(plugin)

    def add_system(self, system: System) -> None:
        """Add one system instance (at most one per class)."""
        if not isinstance(system, System):
            raise InvalidValueError(f"{system!r} is not an engine System instance")
        if any(type(s) is type(system) for s in self._systems):
            raise ScheduleError(f"the world already has a {system.label()} (one instance per system class)")
        system.world = self
        self._systems.append(system)
        self._dirty = True

    def add_chain(self, *systems: System) -> None:
        """Add systems that run in the given order (each after the one before it), e.g. a plugin's passes."""
        for system in systems:
            self.add_system(system)
        for first, second in zip(systems, systems[1:]):
            self._chains.append((first.label(), second.label()))

    def system(self, kind: type[System]) -> System:
        """The added system of class ``kind``."""
        for s in self._systems:
            if type(s) is kind:
                return s
        raise MissingResourceError(f"the world has no {kind.__name__} system")

    def finalize(self) -> list[System]:
        """Order the systems, register the active ones with esper; return them in run order.

        Raises :class:`ScheduleError` for cycles and
        :class:`~engine.errors.UnknownColumnError` for undeclared columns.
        Called by :meth:`step` whenever systems or resources changed.
        """
        self._check_open()
        notes: list[str] = []
        ordered = order_systems(self._systems, self._chains, notes)
        check_columns(ordered, self.agents.schema)
        for line in notes:
            if line not in self.schedule_notes:
                warnings.warn(line, ScheduleWarning, stacklevel=2)
        self.schedule_notes = notes
        active, dormant = [], {}
        for s in ordered:
            missing = tuple(k.__name__ for k in s.resources() if k not in self._resources)
            if missing:
                dormant[s.label()] = missing
            else:
                active.append(s)
        for s in active:  # every setup before anything is committed: a failure leaves the world re-finalisable
            if id(s) not in self._ready:
                s.setup(self)
                self._ready.add(id(s))
        esper.switch_world(self.name)
        for s in self._active:
            esper.remove_processor(type(s))
        for priority, s in enumerate(reversed(active)):
            esper.add_processor(s, priority=priority)
        self.agents.freeze()
        self._active, self._dormant = active, dormant
        simulate = [s for s in active if s.phase == Phase.SIMULATE]
        self._last_simulate = simulate[-1] if simulate else None
        self._finalized, self._dirty = True, False
        return list(active)

    @property
    def active_systems(self) -> list[System]:
        """Systems that run, in run order (after the last finalise)."""
        return list(self._active)

    @property
    def dormant(self) -> dict[str, tuple[str, ...]]:
        """Dormant system names mapped to the resource types they lack."""
        return dict(self._dormant)

    # -- stepping -------------------------------------------------------
    def step(self, dt: float) -> None:
        """Advance every active system by ``dt`` seconds (finite, >= 0)."""
        try:
            dt = float(dt)
        except (TypeError, ValueError):
            raise InvalidValueError(f"dt must be a number of seconds, got {dt!r}") from None
        if not math.isfinite(dt) or dt < 0.0:
            raise InvalidValueError(f"dt must be finite and >= 0, got {dt!r}")
        self._check_open()
        if self._dirty:
            self.finalize()
        self.timings = {}
        esper.switch_world(self.name)
        if self.rollback:
            if self._undo_log is None:
                self._undo_log = StepUndo(self.agents)
            else:
                self._undo_log.start()
        self._undo = self._undo_log if self.rollback else None
        try:
            with step_threads(self.agents.count, self.parallel_from):
                esper.process(dt)
        except BaseException as exc:
            if self._undo is not None:
                if self._undo.restore():
                    exc.add_note(f"{self.name}: the step was undone; the agents are as before it")
                else:
                    exc.add_note(f"{self.name}: the population changed during the step, so it was not undone")
            raise
        finally:
            self._undo = None
        self.time += dt
        self.frame += 1

    def _execute(self, system: System, dt: float) -> None:
        """Run one system for esper: apply run_if, time it, guard its writes."""
        name = system.label()
        if not system.run_if():
            self.timings[name] = 0.0
            return
        before = self._capture(system) if self.guard_writes else None
        if self._undo is not None and system.writes:
            self._undo.before(system.write_names())
        start = time.perf_counter()
        system.run(dt)
        ms = (time.perf_counter() - start) * 1e3
        if system is self._last_simulate:
            self._check_finite(system)
        if before is not None:
            self._check_writes(system, *before)
        self.timings[name] = ms
        self.total_ms[name] = self.total_ms.get(name, 0.0) + ms
        self.runs[name] = self.runs.get(name, 0) + 1

    def _check_finite(self, system: System) -> None:
        """After SIMULATE: every position finite, else NonFiniteError naming the agents."""
        position = self.agents["position"]
        if np.isfinite(position).all():  # one pass; measured 0.75 ms at 1M agents, the fastest tried here
            return
        rows = np.flatnonzero(~np.isfinite(position).all(axis=1))
        raise NonFiniteError(f"after SIMULATE ({system.label()} last) agents {self.agents.ids_of(rows[:5]).tolist()} "
                             f"have non-finite positions {position[rows[:3]].tolist()} ({len(rows)} in all)")

    def _capture(self, system: System) -> tuple[np.ndarray, dict[str, np.ndarray], dict[type, object]]:
        read_only = {k: fingerprint(self._resources[k]) for k in system.needs if k in self._resources}
        return self.agents.ids.copy(), {n: self.agents[n].copy() for n in self.agents.schema}, read_only

    def _check_writes(self, system: System, ids: np.ndarray, columns: dict[str, np.ndarray],
                      read_only: dict[type, object]) -> None:
        """Raise :class:`WriteGuardError` if ``system`` changed undeclared state."""
        for kind, before in read_only.items():
            if fingerprint(self._resources.get(kind)) != before:
                raise WriteGuardError(f"{system.label()} changed the resource {kind.__name__}, which it declares "
                                      f"in needs (read-only); declare it in needs_mut")
        now = self.agents.ids  # reordering rows is allowed; adding or removing agents must be declared
        if (now.size != ids.size or not np.array_equal(np.sort(now), np.sort(ids))) and not system.changes_population:
            raise WriteGuardError(f"{system.label()} changed the population but does not declare changes_population")
        alive = self.agents.is_alive(ids)
        rows_now = self.agents.rows_of(ids[alive])
        written = system.write_names()
        for name, old in columns.items():
            if name in written:
                continue
            new = self.agents[name][rows_now]
            if old[alive].tobytes() != new.tobytes():
                raise WriteGuardError(f"{system.label()} changed column {name!r}, which it does not declare in writes")

    # -- snapshots ------------------------------------------------------
    def save(self, path: str | os.PathLike) -> None:
        """Write agents, clock and random state to ``path`` (.npz) atomically."""
        arrays = self.agents.to_arrays()
        clock = {"time": self.time, "frame": self.frame, "seed": self.seed, "rng": self.rng.bit_generator.state}
        arrays["_world"] = np.frombuffer(json.dumps(clock).encode(), dtype=np.uint8)
        save_npz(path, arrays)

    def load(self, path: str | os.PathLike) -> None:
        """Restore agents, clock and random state written by :meth:`save`."""
        arrays = load_npz(path)
        try:  # everything is checked before anything is replaced
            clock = json.loads(bytes(np.asarray(arrays.pop("_world"), np.uint8)).decode())
            bit_generator = type(self.rng.bit_generator)()
            bit_generator.state = clock["rng"]
            when, frame, seed = float(clock["time"]), clock["frame"], clock["seed"]
            if not (math.isfinite(when) and when >= 0):
                raise ValueError(f"time {when!r} is not a finite, non-negative number of seconds")
            for key, value in (("frame", frame), ("seed", seed)):
                if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                    raise ValueError(f"{key} {value!r} is not a non-negative integer")
        except (KeyError, ValueError, TypeError, AttributeError, UnicodeDecodeError) as exc:
            raise SnapshotError(f"snapshot {os.fspath(path)!r} has no valid world clock: {exc}") from None
        self.agents.load_arrays(arrays)
        self.rng = np.random.Generator(bit_generator)
        self.time, self.frame, self.seed = when, frame, seed

    def state_hash(self) -> str:
        """Hash of the agent state (see :meth:`AgentStore.state_hash`)."""
        return self.agents.state_hash()

    def _check_open(self) -> None:
        if self._closed:
            raise InvalidValueError(f"world {self.name!r} is closed")
