"""Undo of one step: copies of the columns systems write, taken on first write, restored by agent id.

While a step runs, each system's declared ``writes`` are copied the first
time a system that writes them is about to run, with the row order (ids)
of that moment; rows that only move (a permutation) need no copy. When the
step fails, every copied column is written back to the agents it was taken
from and the rows are put back in their order from the start of the step,
so the world's agents are exactly as before the step. A step that changed
the population cannot be undone (the error says so). Resources are not
part of the undo.

Cost: one copy of each written column per step (about 40 bytes an agent
for the navigation systems), plus the ids once per change of row order.
"""

from __future__ import annotations

import numpy as np

from engine.store import AgentStore


class StepUndo:
    """The undo log of one store, reset at the start of every step; its buffers are kept between steps."""

    def __init__(self, agents: AgentStore) -> None:
        self.agents = agents
        self._buffers: dict[str, np.ndarray] = {}  # reused: a fresh 40 MB a step costs more in page faults
        self.start()

    def _buffer(self, key: str, like: np.ndarray) -> np.ndarray:
        buf = self._buffers.get(key)
        if buf is None or buf.shape[1:] != like.shape[1:] or buf.dtype != like.dtype or len(buf) < len(like):
            buf = self._buffers[key] = np.empty((self.agents.capacity, *like.shape[1:]), like.dtype)
        out = buf[: len(like)]
        np.copyto(out, like)
        return out

    def start(self) -> None:
        """Begin a new step."""
        self.start_ids = self._buffer("_ids0", self.agents.ids)
        self._ids_at: dict[int, np.ndarray] = {self.agents.row_version: self.start_ids}
        self.saved: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def before(self, written: tuple[str, ...]) -> None:
        """Copy the columns in ``written`` not copied yet this step."""
        missing = [name for name in written if name not in self.saved]
        if not missing:
            return
        version = self.agents.row_version
        ids = self._ids_at.get(version)
        if ids is None:
            ids = self._ids_at[version] = self._buffer(f"_ids{len(self._ids_at)}", self.agents.ids)
        for name in missing:
            self.saved[name] = (self._buffer(name, self.agents[name]), ids)

    def restore(self) -> bool:
        """Put the agents back as they were at the start of the step; False if the population changed."""
        agents = self.agents
        now = agents.ids
        if now.size != self.start_ids.size or not np.array_equal(np.sort(now), np.sort(self.start_ids)):
            return False
        for name, (values, ids) in self.saved.items():
            agents.column(name)[agents.rows_of(ids)] = values
        agents.permute(agents.rows_of(self.start_ids))
        return True
