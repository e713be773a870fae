"""Column schemas: one declaration per agent component.

A :class:`Column` names one struct-of-arrays column of the agent store: its
dtype, its per-agent shape, the value new agents get and a one-line doc that
states the unit. Columns are declared once, here or in a plugin, and the
store allocates ``(capacity, *shape)`` arrays from them.
"""

from __future__ import annotations

import keyword
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Column"]


@dataclass(frozen=True)
class Column:
    """Schema of one agent column.

    Parameters
    ----------
    name : str
        snake_case identifier, unique in a world.
    dtype : numpy dtype-like
        Element type (float32 for per-agent state, by convention).
    shape : tuple of int
        Per-agent shape; ``()`` for a scalar column, ``(3,)`` for a vector.
    default : scalar or array-like
        Value of the column for agents spawned without one; broadcast to
        ``shape``.
    doc : str
        One line with the meaning and unit, e.g. ``"walking speed, m/s"``.
    low, high : float or None
        Allowed range of every element (inclusive), checked wherever values
        come in from outside (spawn, assignment, snapshots); None: unbounded.
    derived_from : str or None
        For a column added to a schema after snapshots were saved without
        it: the column (of the same dtype and shape) whose values such a
        snapshot gives it on load, with a :class:`engine.errors.SnapshotWarning`;
        None: a snapshot without it is refused.
    """

    name: str
    dtype: np.dtype
    shape: tuple[int, ...] = ()
    default: object = 0
    doc: str = ""
    low: float | None = None
    high: float | None = None
    derived_from: str | None = None
    default_row: np.ndarray = field(init=False, repr=False, compare=False)  # (*shape,) of dtype

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.isidentifier() or keyword.iskeyword(self.name):
            raise ValueError(f"column name {self.name!r} is not a valid identifier")
        if self.name.startswith("_"):
            raise ValueError(f"column name {self.name!r} must not start with '_' (reserved)")
        if self.derived_from is not None and (not isinstance(self.derived_from, str)
                                              or not self.derived_from.isidentifier()
                                              or self.derived_from == self.name):
            raise ValueError(f"column {self.name!r}: derived_from {self.derived_from!r} must name another column")
        dtype = np.dtype(self.dtype)
        if dtype.kind not in "biuf":
            raise ValueError(f"column {self.name!r}: dtype {dtype} is not a bool, integer or float type")
        shape = tuple(int(s) for s in np.atleast_1d(self.shape)) if self.shape != () else ()
        if any(s <= 0 for s in shape):
            raise ValueError(f"column {self.name!r}: shape {self.shape!r} must have positive sizes")
        try:
            row = np.broadcast_to(np.asarray(self.default, dtype=np.float64 if dtype.kind == "f" else None), shape)
        except ValueError as exc:
            raise ValueError(f"column {self.name!r}: default {self.default!r} does not fit shape {shape}") from exc
        if dtype.kind == "f" and not np.all(np.isfinite(row)):
            raise ValueError(f"column {self.name!r}: default {self.default!r} is not finite")
        object.__setattr__(self, "dtype", dtype)
        object.__setattr__(self, "shape", shape)
        object.__setattr__(self, "default_row", row.astype(dtype))

    def allocate(self, capacity: int) -> np.ndarray:
        """Return a ``(capacity, *shape)`` array filled with the default."""
        out = np.empty((capacity, *self.shape), dtype=self.dtype)
        out[...] = self.default_row
        return out

    def coerce(self, values: object, n: int) -> np.ndarray:
        """Validate ``values`` for ``n`` new agents; return ``(n, *shape)`` of ``dtype``.

        Raises ``ValueError`` naming the column when the values do not
        broadcast to the column's shape, or when a float column gets a
        non-finite value (the first bad agent index is named).
        """
        raw = np.asarray(values)
        if raw.dtype.kind not in "biuf":
            raise ValueError(f"column {self.name!r}: values of dtype {raw.dtype} are not numeric")
        try:
            full = np.broadcast_to(raw, (n, *self.shape))
        except ValueError as exc:
            raise ValueError(
                f"column {self.name!r}: values of shape {raw.shape} do not fit {n} agents of shape {self.shape}"
            ) from exc
        if raw.dtype.kind == "f" and n:
            flat = full.reshape(n, -1)
            good = np.isfinite(flat).all(axis=1)
            if self.dtype.kind != "f":
                good &= (np.where(np.isfinite(flat), flat, 0) % 1 == 0).all(axis=1)
            if not good.all():
                bad = int(np.flatnonzero(~good)[0])
                what = "non-finite" if self.dtype.kind == "f" else "non-integral or non-finite"
                raise ValueError(f"column {self.name!r}: agent {bad} of this spawn has a {what} value {full[bad]!r}")
        return full.astype(self.dtype, copy=False)
