"""Throng engine core: agent store, world, systems, phases, plugins.

Importing it sets ``OMP_WAIT_POLICY=PASSIVE`` unless it is set already:
numba's OpenMP threads then sleep instead of spinning while they wait, so
a process sharing the CPU costs a navigation step 1.6-2.0x (three runs)
instead of 2.4-2.5x (unset), for about 12% more time alone (2 cores,
5,000 agents: ``python -m benchmarks.navigation --contention``, with
``OMP_WAIT_POLICY`` set or not). It also keys numba's cache of compiled
kernels by the sources (:mod:`engine.jit_cache`), so a kernel never runs
code compiled from an older version of a file it inlines.
"""

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before numba starts its OpenMP threads

from engine.jit_cache import use_keyed_cache  # noqa: E402

use_keyed_cache()  # before any kernel is defined: compiled kernels cached per version of the sources

from engine.errors import (
    AssetWarning,
    EngineError,
    InvalidValueError,
    MissingResourceError,
    NonFiniteError,
    PluginError,
    ScheduleError,
    ScheduleWarning,
    ShaderError,
    SnapshotError,
    SnapshotWarning,
    UnknownColumnError,
    WriteGuardError,
)
from engine.plugins import load_plugin
from engine.store import AgentStore
from engine.system import Phase, System, optional
from engine.timing import format_timings
from engine.world import Plugin, World

__all__ = [
    "AssetWarning",
    "AgentStore",
    "EngineError",
    "InvalidValueError",
    "MissingResourceError",
    "NonFiniteError",
    "PluginError",
    "Phase",
    "Plugin",
    "ScheduleError",
    "ScheduleWarning",
    "ShaderError",
    "SnapshotError",
    "SnapshotWarning",
    "System",
    "UnknownColumnError",
    "World",
    "WriteGuardError",
    "format_timings",
    "load_plugin",
    "optional",
]
