"""Errors the engine raises; each message names the offending value."""

from __future__ import annotations


class EngineError(Exception):
    """Base class of every error the engine raises on purpose."""


class InvalidValueError(EngineError, ValueError):
    """A bad argument or input value (NaN, negative size, bad dt...)."""


class UnknownColumnError(EngineError, KeyError):
    """A column name that no schema declares."""

    def __str__(self) -> str:  # KeyError quotes its message; keep it readable
        return str(self.args[0]) if self.args else ""


class NonFiniteError(InvalidValueError):
    """Agent state that is NaN or infinite; the message names the agents."""


class PluginError(EngineError):
    """A plugin that failed to build or load; the message names it."""


class ScheduleError(EngineError):
    """Systems that cannot be ordered or declared inconsistently."""


class AssetWarning(UserWarning):
    """A character or city file that loads but looks wrong (axis, facing, missing material)."""


class ScheduleWarning(UserWarning):
    """An optional ordering target that is not in the world (the edge is dropped)."""


class ShaderError(EngineError):
    """A GLSL program that does not compile or link; the message names the file and line."""


class MissingResourceError(EngineError, LookupError):
    """A resource type that the world does not hold."""


class WriteGuardError(EngineError, AssertionError):
    """A system changed a column (or the population) it did not declare."""


class SnapshotError(EngineError):
    """A snapshot file that is missing, corrupt or does not match the schema."""


class SnapshotWarning(UserWarning):
    """A snapshot that loads but was saved by an older schema (a column derived from another on load)."""
