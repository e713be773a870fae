"""Helpers for tests of systems: the write guard, and snapshots as an older schema wrote them."""

from __future__ import annotations

import json
import os

import numpy as np

from engine.store import load_npz, save_npz
from engine.world import World


def step_guarded(world: World, dt: float, steps: int = 1) -> None:
    """Step ``world`` with the write guard on.

    Every system is checked after its own run: a change to a column it does
    not list in ``writes``, or to the population without
    ``changes_population``, raises :class:`~engine.errors.WriteGuardError`
    naming the system and the column.
    """
    previous = world.guard_writes
    world.guard_writes = True
    try:
        for _ in range(steps):
            world.step(dt)
    finally:
        world.guard_writes = previous


def drop_snapshot_column(path: str | os.PathLike, name: str) -> None:
    """Rewrite the snapshot at ``path`` (an agent store's or a world's) as a schema without column ``name``
    would have saved it: the column and its entry in the stored schema left out."""
    arrays = load_npz(path)
    meta = json.loads(bytes(arrays["_meta"]).decode())
    meta["columns"] = [column for column in meta["columns"] if column[0] != name]
    arrays["_meta"] = np.frombuffer(json.dumps(meta).encode(), np.uint8)
    del arrays[f"col_{name}"]
    save_npz(path, arrays)
