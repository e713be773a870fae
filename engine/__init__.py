"""Throng engine core: agent store, world, systems, phases, plugins."""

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
    "System",
    "UnknownColumnError",
    "World",
    "WriteGuardError",
    "format_timings",
    "load_plugin",
    "optional",
]
