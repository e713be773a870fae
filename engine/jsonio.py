"""JSON that is always valid: numpy scalars become numbers, NaN and infinities become null.

``json.dumps`` writes a bare ``NaN`` for a float NaN, which no JSON parser
accepts; metrics with 0 agents (a mean over nothing) produce exactly that.
"""

from __future__ import annotations

import json
import math

import numpy as np


def plain(value: object) -> object:
    """``value`` with numpy types turned into Python ones and non-finite floats into None, recursively."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        value = float(value)
        return value if math.isfinite(value) else None
    return value


def dumps(value: object, indent: int | None = 1) -> str:
    """Strict JSON text of ``value`` (see the module docstring)."""
    return json.dumps(plain(value), indent=indent, allow_nan=False)
