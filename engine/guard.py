"""Fingerprints of resources, for the write guard: did a system change a resource it only reads?

A fingerprint walks dataclasses, dicts, lists, tuples and numpy arrays
down to their numbers (arrays by a hash of their bytes, shape and dtype);
any other object (GL handles, functions) counts by identity only, so the
guard sees a swapped object but not what happens inside it.

"""

from __future__ import annotations

import dataclasses
import hashlib
from typing import Any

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
