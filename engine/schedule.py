"""Ordering of systems: phases first, then ``after`` edges, then declaration order.

The result is a list from which the world derives esper priorities (esper
runs higher priorities first). Cycles and edges that point into a later
phase are rejected with a message naming the systems involved.
"""

from __future__ import annotations

import heapq
from collections.abc import Iterable, Mapping, Sequence

from engine.errors import ScheduleError, UnknownColumnError
from engine.system import System


def order_systems(systems: Sequence[System]) -> list[System]:
    """Return ``systems`` sorted by phase, then topologically by ``after``.

    Within a phase, ties keep the order in which systems were added.
    ``after`` entries naming classes that are not in ``systems`` are ignored.
    """
    by_class = {type(s): s for s in systems}
    index = {type(s): i for i, s in enumerate(systems)}
    for system in systems:
        for dep in system.after:
            other = by_class.get(dep)
            if other is not None and other.phase > system.phase:
                raise ScheduleError(
                    f"{system.label()} ({system.phase.name}) is declared after "
                    f"{other.label()}, which runs in the later phase {other.phase.name}"
                )
    ordered: list[System] = []
    for phase in sorted({s.phase for s in systems}):
        members = [type(s) for s in systems if s.phase == phase]
        ordered.extend(by_class[c] for c in _toposort(members, index))
    return ordered


def _toposort(members: list[type[System]], index: Mapping[type, int]) -> list[type[System]]:
    """Kahn's algorithm with declaration order as the tie break."""
    member_set = set(members)
    deps = {c: [d for d in c.after if d in member_set and d is not c] for c in members}
    for c in members:
        if c in c.after:
            raise ScheduleError(f"{c.label()} is declared after itself")
    waiting = {c: len(deps[c]) for c in members}
    dependants: dict[type, list[type]] = {c: [] for c in members}
    for c, ds in deps.items():
        for d in ds:
            dependants[d].append(c)
    ready = [(index[c], c.label(), c) for c in members if waiting[c] == 0]
    heapq.heapify(ready)
    out: list[type[System]] = []
    while ready:
        _, _, c = heapq.heappop(ready)
        out.append(c)
        for nxt in dependants[c]:
            waiting[nxt] -= 1
            if waiting[nxt] == 0:
                heapq.heappush(ready, (index[nxt], nxt.label(), nxt))
    if len(out) < len(members):
        raise ScheduleError(f"systems form a cycle: {' -> '.join(_find_cycle(deps, set(members) - set(out)))}")
    return out


def _find_cycle(deps: Mapping[type, list[type]], stuck: set[type]) -> list[str]:
    """Names along one cycle among the systems Kahn's algorithm could not place."""
    start = min(stuck, key=lambda c: c.label())
    path, seen = [start], {start: 0}
    node = start
    while True:
        node = next(d for d in deps[node] if d in stuck)
        if node in seen:
            cycle = path[seen[node]:] + [node]
            return [c.label() for c in reversed(cycle)]
        seen[node] = len(path)
        path.append(node)


def check_columns(systems: Iterable[System], declared: Iterable[str]) -> None:
    """Raise :class:`UnknownColumnError` for a read or write of an undeclared column."""
    known = set(declared)
    for system in systems:
        for access, names in (("reads", system.reads), ("writes", system.writes)):
            missing = sorted(set(names) - known)
            if missing:
                raise UnknownColumnError(
                    f"{system.label()} {access} unknown columns {missing}; declared: {sorted(known)}"
                )
