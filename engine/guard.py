"""Fingerprints of resources, for the write guard: did a system change a resource it only reads?

A fingerprint walks dataclasses, dicts, lists, tuples and numpy arrays
down to their numbers (arrays by a hash of their bytes, shape and dtype);
any other object (GL handles, functions) counts by identity only, so the
guard sees a swapped object but not what happens inside it.

:func:`first_non_finite` is the world's per-step check of positions.
"""

from __future__ import annotations

import dataclasses
import hashlib
from typing import Any

import numba as nb
import numpy as np

_MAX_DEPTH = 6


def fingerprint(obj: Any, depth: int = 0) -> Any:
    """A comparable, hashable summary of ``obj``'s plain-data state."""
    if obj is None or isinstance(obj, (bool, int, float, str, bytes, np.generic)):
        return obj
    if isinstance(obj, np.ndarray):
        digest = hashlib.blake2b(np.ascontiguousarray(obj).view(np.uint8).reshape(-1), digest_size=16).hexdigest()
        return ("ndarray", obj.shape, obj.dtype.str, digest)
    if depth >= _MAX_DEPTH:
        return ("object", id(obj))
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return (type(obj).__name__,) + tuple((f.name, fingerprint(getattr(obj, f.name), depth + 1))
                                             for f in dataclasses.fields(obj))
    if isinstance(obj, dict):
        return ("dict",) + tuple((repr(k), fingerprint(v, depth + 1)) for k, v in obj.items())
    if isinstance(obj, (list, tuple)):
        return (type(obj).__name__,) + tuple(fingerprint(v, depth + 1) for v in obj)
    return ("object", id(obj))


@nb.njit(cache=True)
def first_non_finite(values):
    """Row of the first non-finite value of ``values`` (n, k) float32, or -1 (stops at the first)."""
    for r in range(values.shape[0]):
        for c in range(values.shape[1]):
            v = values[r, c]
            if not (v - v == 0.0):  # NaN and inf alike; one subtraction, no call
                return r
    return -1
