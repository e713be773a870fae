"""How many threads one step's numba kernels use: one for a small crowd.

Each parallel kernel wakes numba's other threads (they sleep between
kernels: ``OMP_WAIT_POLICY=PASSIVE``, :mod:`engine`), and a navigation
step runs about a dozen of them, so a small crowd steps faster on the
calling thread alone: on 2 cores the default city's step after 20 s took
2.34-2.35x as long on 2 threads as on one at 1,000 agents, 1.07-1.09x at
3,000, 0.96-0.98x at 4,000 (the crossing) and 0.71-0.72x at 10,000, in
two runs (``python -m benchmarks.threads``, ``docs/report/threads.txt``).
:class:`engine.World` steps a crowd of
fewer than its ``parallel_from`` agents (:data:`PARALLEL_FROM` by
default) on one thread and restores numba's thread count after the step.
The navigation systems step a crowd bit for bit the same on any number
of threads (``tests/test_crowd_flow.py``), so for them this changes only
the speed; a plugin whose kernel sums in parallel may round differently.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numba

PARALLEL_FROM = 4_000  # agents: smaller crowds step on one thread (where 2 threads start to pay)


def threads_for(agents: int, parallel_from: int) -> int:
    """The threads a step of ``agents`` agents runs on: 1 when fewer than ``parallel_from``, else numba's count as
    set now (``NUMBA_NUM_THREADS``, or :func:`numba.set_num_threads` in this thread)."""
    return 1 if agents < parallel_from else numba.get_num_threads()


@contextmanager
def step_threads(agents: int, parallel_from: int) -> Iterator[int]:
    """numba's threads for one step of ``agents`` agents (:func:`threads_for`); yields the count, restores the
    count set before after the step."""
    before = numba.get_num_threads()
    threads = threads_for(agents, parallel_from)
    if threads == before:
        yield threads
        return
    numba.set_num_threads(threads)
    try:
        yield threads
    finally:
        numba.set_num_threads(before)
