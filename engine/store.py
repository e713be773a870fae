"""Struct-of-arrays agent store.

Each declared :class:`~components.Column` is one numpy array of fixed
capacity; the first ``count`` rows are the live agents, dense. Agents have
stable int64 ids that are never reused; ``despawn`` compacts by moving the
last live rows into the holes (swap-with-last), so row order changes but
every value follows its id. Capacity doubles inside ``spawn`` when needed,
never inside a system's step.

Views returned by :meth:`AgentStore.column` alias the storage: re-fetch them
after a spawn, which may reallocate.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import warnings
from collections.abc import Iterable, Mapping

import numpy as np

from components.column import Column
from engine.atomic import atomic_write
from engine.errors import InvalidValueError, SnapshotError, SnapshotWarning, UnknownColumnError

SNAPSHOT_FORMAT = "throng-agents"
SNAPSHOT_VERSION = 1
MAX_IDS = 2**31  # ids ever issued by one store (the id -> row map is dense: 16 GiB at the limit)


class AgentStore:
    """Fixed-capacity columns of agent state with stable ids.

    Parameters
    ----------
    columns : iterable of Column
        Initial schema; more may be declared until :meth:`freeze`.
    capacity : int
        Rows allocated up front (>= 0).
    """

    def __init__(self, columns: Iterable[Column] = (), capacity: int = 1024) -> None:
        capacity = _check_capacity(capacity)
        self._schema: dict[str, Column] = {}
        self._data: dict[str, np.ndarray] = {}
        self._capacity = capacity
        self._count = 0
        self._ids = np.zeros(capacity, dtype=np.int64)
        self._row_of_id = np.full(max(capacity, 1), -1, dtype=np.int64)
        self._next_id = 0
        self._frozen = False
        self._views: dict[str, np.ndarray] = {}  # live-row views, dropped whenever count or storage changes
        self._bounds: dict[str, tuple[float | None, float | None]] = {}
        self.row_version = 0  # bumped whenever rows move, appear or disappear (for undo by id)
        for column in columns:
            self.declare(column)

    # -- schema ---------------------------------------------------------
    def declare(self, column: Column) -> None:
        """Add a column; redeclaring an identical schema is a no-op."""
        if not isinstance(column, Column):
            raise TypeError(f"expected a Column, got {type(column).__name__}")
        known = self._schema.get(column.name)
        if known is not None:
            if (known.dtype, known.shape) != (column.dtype, column.shape):
                raise InvalidValueError(
                    f"column {column.name!r} is already declared as {known.dtype}{known.shape}, "
                    f"not {column.dtype}{column.shape}"
                )
            return
        if self._frozen:
            raise InvalidValueError(f"column {column.name!r} declared after the world was finalised")
        self._schema[column.name] = column
        data = column.allocate(self._capacity)
        self._data[column.name] = data
        self._views.clear()

    def constrain(self, name: str, low: float | None = None, high: float | None = None) -> None:
        """Allow only ``low <= value <= high`` in column ``name`` from now on (e.g. an index: 0..count-1).

        Checked on spawn, on assignment through ``store[name] = ...`` and on
        snapshot restore; the live values must already satisfy it.
        """
        if name not in self._schema:
            raise UnknownColumnError(f"cannot constrain unknown column {name!r}; declared: {sorted(self._schema)}")
        self._check_range(name, self.column(name), low, high, "live values")
        self._bounds[name] = (low, high)

    def bounds(self, name: str) -> tuple[float | None, float | None]:
        """The allowed (low, high) of a column: its own, narrowed by :meth:`constrain`."""
        column = self._schema[name]
        low, high = self._bounds.get(name, (None, None))
        lows = [v for v in (column.low, low) if v is not None]
        highs = [v for v in (column.high, high) if v is not None]
        return (max(lows) if lows else None), (min(highs) if highs else None)

    def check(self, name: str, values: np.ndarray, where: str) -> None:
        """Raise :class:`InvalidValueError` if ``values`` of column ``name`` are outside its bounds or not finite."""
        values = np.asarray(values)
        if values.dtype.kind == "f" and values.size and not np.isfinite(values).all():
            bad = np.flatnonzero(~np.isfinite(values.reshape(len(values), -1)).all(axis=1))
            raise InvalidValueError(f"{where}: column {name!r} has non-finite values at rows {bad[:5].tolist()}")
        self._check_range(name, values, *self.bounds(name), where)

    @staticmethod
    def _check_range(name, values, low, high, where) -> None:
        values = np.asarray(values)
        if not values.size or (low is None and high is None):
            return
        flat = values.reshape(len(values), -1) if values.ndim else values.reshape(1, 1)
        out = np.zeros(len(flat), bool)
        if low is not None:
            out |= (flat < low).any(axis=1)
        if high is not None:
            out |= (flat > high).any(axis=1)
        if out.any():
            rows = np.flatnonzero(out)
            raise InvalidValueError(f"{where}: column {name!r} must stay within [{low}, {high}]; rows "
                                    f"{rows[:5].tolist()} hold {flat[rows[:5]].reshape(-1)[:5].tolist()}")

    def drop_columns(self, names: Iterable[str]) -> None:
        """Forget columns declared since (a plugin that failed to build); refused once frozen."""
        names = [n for n in names if n in self._schema]
        if names and self._frozen:
            raise InvalidValueError(f"cannot drop columns {names} of a finalised world")
        for name in names:
            del self._schema[name], self._data[name]
            self._bounds.pop(name, None)
        self._views.clear()

    def freeze(self) -> None:
        """Forbid further declarations (called when the world is finalised)."""
        self._frozen = True

    @property
    def schema(self) -> Mapping[str, Column]:
        """Declared columns by name."""
        return dict(self._schema)

    def __contains__(self, name: object) -> bool:
        return name in self._schema

    # -- sizes ----------------------------------------------------------
    @property
    def count(self) -> int:
        """Number of live agents."""
        return self._count

    def __len__(self) -> int:
        return self._count

    @property
    def capacity(self) -> int:
        """Rows allocated per column."""
        return self._capacity

    def reserve(self, capacity: int) -> None:
        """Grow every column to hold at least ``capacity`` agents (never shrinks)."""
        capacity = _check_capacity(capacity)
        if capacity <= self._capacity:
            return
        for name, column in self._schema.items():
            grown = column.allocate(capacity)
            grown[: self._count] = self._data[name][: self._count]
            self._data[name] = grown
        ids = np.zeros(capacity, dtype=np.int64)
        ids[: self._count] = self._ids[: self._count]
        self._ids = ids
        self._capacity = capacity
        self._views.clear()

    # -- access ---------------------------------------------------------
    def column(self, name: str) -> np.ndarray:
        """View ``(count, *shape)`` of the live rows of column ``name``."""
        view = self._views.get(name)
        if view is None:
            try:
                view = self._views[name] = self._data[name][: self._count]
            except KeyError:
                raise UnknownColumnError(f"unknown column {name!r}; declared: {sorted(self._schema)}") from None
        return view

    __getitem__ = column

    def __setitem__(self, name: str, values: object) -> None:
        """Assign ``values`` (broadcast to ``(count, *shape)``) to the live rows of ``name``.

        This makes ``store["heading"] += 1`` work. A column with bounds
        (its own or from :meth:`constrain`) is checked before anything is
        written; otherwise values are trusted (systems write them).
        """
        live = self.column(name)
        if values is not live:  # ``+=`` hands back the very view it was given
            if self.bounds(name) != (None, None):
                self._check_range(name, np.broadcast_to(np.asarray(values), live.shape), *self.bounds(name),
                                  "assignment")
            live[...] = values

    @property
    def ids(self) -> np.ndarray:
        """View ``(count,) int64`` of the ids of the live rows, in row order."""
        return self._ids[: self._count]

    def rows_of(self, ids: object) -> np.ndarray:
        """Rows ``(n,) int64`` of live agent ``ids``; raises for dead or unknown ids."""
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
        inside = (ids >= 0) & (ids < self._next_id)
        rows = np.full(ids.shape, -1, dtype=np.int64)
        rows[inside] = self._row_of_id[ids[inside]]
        if (rows < 0).any():
            bad = ids[rows < 0][:5].tolist()
            raise InvalidValueError(f"agent ids {bad} are not alive")
        return rows

    def ids_of(self, rows: object) -> np.ndarray:
        """Ids ``(n,) int64`` of live ``rows``."""
        rows = np.asarray(rows, dtype=np.int64).reshape(-1)
        if ((rows < 0) | (rows >= self._count)).any():
            raise InvalidValueError(f"rows outside 0..{self._count - 1}: {rows[(rows < 0) | (rows >= self._count)][:5].tolist()}")
        return self._ids[rows]

    def is_alive(self, ids: object) -> np.ndarray:
        """Bool mask ``(n,)``: which of ``ids`` are live agents."""
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
        inside = (ids >= 0) & (ids < self._next_id)
        alive = np.zeros(ids.shape, dtype=bool)
        alive[inside] = self._row_of_id[ids[inside]] >= 0
        return alive

    # -- population -----------------------------------------------------
    def spawn(self, n: int, **values: object) -> np.ndarray:
        """Add ``n`` agents; return their new ids ``(n,) int64``.

        Keyword arguments give column values broadcast to ``(n, *shape)``;
        other columns take their defaults. All values are validated before
        anything changes, so a bad value leaves the store as it was.
        """
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise InvalidValueError(f"spawn count must be a non-negative integer, got {n!r}")
        n = int(n)
        unknown = sorted(set(values) - set(self._schema))
        if unknown:
            raise UnknownColumnError(f"spawn got unknown columns {unknown}; declared: {sorted(self._schema)}")
        try:
            coerced = {name: self._schema[name].coerce(v, n) for name, v in values.items()}
        except ValueError as exc:
            raise InvalidValueError(str(exc)) from None
        for name, v in coerced.items():
            self._check_range(name, v, *self.bounds(name), "spawn")
        start, stop = self._count, self._count + n
        if stop > self._capacity:
            self.reserve(max(stop, 2 * self._capacity, 16))
        for name, column in self._schema.items():
            if name in coerced:
                self._data[name][start:stop] = coerced[name]
            else:
                self._data[name][start:stop] = column.default_row
        if self._next_id + n > MAX_IDS:
            raise InvalidValueError(f"spawn of {n} would pass the id limit {MAX_IDS}")
        new_ids = np.arange(self._next_id, self._next_id + n, dtype=np.int64)
        self._grow_id_map(self._next_id + n)
        self._ids[start:stop] = new_ids
        self._row_of_id[new_ids] = np.arange(start, stop, dtype=np.int64)
        self._next_id += n
        self._count = stop
        self._views.clear()
        self.row_version += 1
        return new_ids

    def despawn(self, ids: object) -> None:
        """Remove live agents ``ids`` (unique); the last rows fill the holes."""
        ids = np.array(ids, dtype=np.int64).reshape(-1)  # a copy: ``ids`` may be a view of our own ids
        if ids.size == 0:
            return
        if np.unique(ids).size != ids.size:
            raise InvalidValueError("despawn got duplicate ids")
        rows = np.sort(self.rows_of(ids))
        new_count = self._count - rows.size
        holes = rows[rows < new_count]
        tail = np.arange(new_count, self._count, dtype=np.int64)
        movers = tail[~np.isin(tail, rows, assume_unique=True)]
        for data in self._data.values():
            data[holes] = data[movers]
        self._ids[holes] = self._ids[movers]
        self._row_of_id[ids] = -1
        self._row_of_id[self._ids[holes]] = holes
        self._count = new_count
        self._views.clear()
        self.row_version += 1

    def permute(self, order: object) -> None:
        """Reorder the live rows: row ``k`` takes the agent at row ``order[k]``; ids follow their values.

        ``order`` must be a permutation of ``0..count-1`` (checked).
        """
        order = np.asarray(order, dtype=np.int64).reshape(-1)
        seen = np.zeros(self._count, bool)
        if order.size == self._count and self._count:
            inside = (order >= 0) & (order < self._count)
            seen[order[inside]] = True
        if order.size != self._count or not seen.all():
            raise InvalidValueError(f"order must be a permutation of the {self._count} live rows")
        for data in self._data.values():  # np.take gathers whole rows: several times faster than data[order] on (n, k)
            data[: self._count] = np.take(data[: self._count], order, axis=0)
        self._ids[: self._count] = self._ids[order]
        self._row_of_id[self._ids[: self._count]] = np.arange(self._count, dtype=np.int64)
        self.row_version += 1

    def clear(self) -> None:
        """Remove every agent (ids are still never reused)."""
        self._row_of_id[self._ids[: self._count]] = -1
        self._count = 0
        self._views.clear()
        self.row_version += 1

    def _grow_id_map(self, needed: int) -> None:
        if needed <= self._row_of_id.size:
            return
        grown = np.full(max(needed, 2 * self._row_of_id.size), -1, dtype=np.int64)
        grown[: self._row_of_id.size] = self._row_of_id
        self._row_of_id = grown

    # -- state ----------------------------------------------------------
    def state_hash(self) -> str:
        """SHA-256 over ids and the live rows of every column, in schema order."""
        digest = hashlib.sha256()
        digest.update(self.ids.tobytes())
        for name in sorted(self._schema):
            digest.update(name.encode())
            digest.update(np.ascontiguousarray(self.column(name)).tobytes())
        return digest.hexdigest()

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Copies of the live state, keyed for an ``.npz`` file."""
        meta = {
            "format": SNAPSHOT_FORMAT,
            "version": SNAPSHOT_VERSION,
            "next_id": self._next_id,
            "columns": [[c.name, c.dtype.str, list(c.shape)] for c in self._schema.values()],
        }
        arrays = {"_meta": np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8), "_ids": self.ids.copy()}
        for name in self._schema:
            arrays[f"col_{name}"] = self.column(name).copy()
        return arrays

    def load_arrays(self, arrays: Mapping[str, np.ndarray]) -> None:
        """Replace the live state with ``arrays`` from :meth:`to_arrays`.

        The stored schema must match the declared one, except that a declared
        column the snapshot lacks takes a copy of its ``derived_from``
        column (an older snapshot: a :class:`SnapshotWarning` says so);
        everything is checked before anything changes.
        """
        try:
            meta = json.loads(bytes(np.asarray(arrays["_meta"], dtype=np.uint8)).decode())
            ids = np.asarray(arrays["_ids"], dtype=np.int64)
            columns = {name: np.asarray(arrays[f"col_{name}"]) for name, _, _ in meta["columns"]}
            next_id = int(meta["next_id"])
            stored = [(name, np.dtype(dt), tuple(shape)) for name, dt, shape in meta["columns"]]
        except (KeyError, ValueError, TypeError) as exc:
            raise SnapshotError(f"snapshot is malformed: {exc}") from None
        if meta.get("format") != SNAPSHOT_FORMAT or meta.get("version") != SNAPSHOT_VERSION:
            raise SnapshotError(
                f"snapshot format {meta.get('format')!r} v{meta.get('version')!r} is not "
                f"{SNAPSHOT_FORMAT!r} v{SNAPSHOT_VERSION}"
            )
        stored, columns = _derive_missing(self._schema, stored, columns)
        declared = [(c.name, c.dtype, c.shape) for c in self._schema.values()]
        if sorted(stored) != sorted(declared):
            raise SnapshotError(f"snapshot columns {sorted(stored)} differ from the declared {sorted(declared)}")
        n = ids.size
        for name, dtype, shape in stored:
            if columns[name].shape != (n, *shape) or columns[name].dtype != dtype:
                raise SnapshotError(f"snapshot column {name!r} has shape {columns[name].shape}, expected {(n, *shape)}")
        if ids.ndim != 1:
            raise SnapshotError(f"snapshot ids must be one-dimensional, got shape {ids.shape}")
        if n and (np.unique(ids).size != n or ids.min() < 0 or ids.max() >= next_id):
            raise SnapshotError("snapshot ids are not unique or exceed its next id")
        if not 0 <= next_id <= MAX_IDS:
            raise SnapshotError(f"snapshot next id {next_id} is outside 0..{MAX_IDS}")
        for name in self._schema:
            try:
                self.check(name, columns[name], "snapshot")
            except InvalidValueError as exc:
                raise SnapshotError(str(exc)) from None
        self.reserve(n)
        for name in self._schema:
            self._data[name][:n] = columns[name]
        self._row_of_id = np.full(max(next_id, self._row_of_id.size), -1, dtype=np.int64)
        self._ids[:n] = ids
        self._row_of_id[ids] = np.arange(n, dtype=np.int64)
        self._next_id = next_id
        self._count = n
        self._views.clear()
        self.row_version += 1

    def save(self, path: str | os.PathLike) -> None:
        """Write the live state to an ``.npz`` file atomically."""
        save_npz(path, self.to_arrays())

    def load(self, path: str | os.PathLike) -> None:
        """Restore the live state from a file written by :meth:`save`."""
        self.load_arrays(load_npz(path))


def _derive_missing(schema: Mapping[str, Column], stored: list, columns: dict) -> tuple[list, dict]:
    """``stored`` (name, dtype, shape) and ``columns`` with each declared column the snapshot lacks filled from
    its ``derived_from`` column where that was stored with the same dtype and shape (warned); the rest as they
    were (a mismatch left for the caller to refuse)."""
    kinds = {name: (dtype, shape) for name, dtype, shape in stored}
    for column in schema.values():
        source = column.derived_from
        if column.name in kinds or source is None or kinds.get(source) != (column.dtype, column.shape):
            continue
        warnings.warn(f"snapshot has no column {column.name!r} (saved before it was declared): taken from "
                      f"{source!r}", SnapshotWarning, stacklevel=4)
        stored = [*stored, (column.name, column.dtype, column.shape)]
        columns = {**columns, column.name: columns[source]}
    return stored, columns


def save_npz(path: str | os.PathLike, arrays: Mapping[str, np.ndarray]) -> None:
    """Write ``arrays`` to an uncompressed ``.npz`` file atomically."""
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    with atomic_write(path) as handle:
        handle.write(buffer.getvalue())


def load_npz(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read every array of an ``.npz`` file; raise :class:`SnapshotError` if unreadable."""
    try:
        with np.load(path, allow_pickle=False) as data:
            return {key: data[key] for key in data.files}
    except FileNotFoundError:
        raise SnapshotError(f"snapshot {os.fspath(path)!r} does not exist") from None
    except Exception as exc:  # zipfile/pickle/format errors all mean "not a valid snapshot"
        raise SnapshotError(f"snapshot {os.fspath(path)!r} is not a readable .npz file: {exc}") from None


def _check_capacity(capacity: object) -> int:
    if isinstance(capacity, bool) or not isinstance(capacity, (int, np.integer)) or capacity < 0:
        raise InvalidValueError(f"capacity must be a non-negative integer, got {capacity!r}")
    return int(capacity)
