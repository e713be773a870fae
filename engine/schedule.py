"""Ordering of systems: phases first, then ``after``/``before`` edges, then declaration order.

The result is a list from which the world derives esper priorities (esper
runs higher priorities first). Targets are system classes or names; a
target absent from the world is an error unless it is marked optional,
then a note (and a :class:`~engine.errors.ScheduleWarning`). Cycles and
edges into a later phase are rejected with a message naming the systems
involved. Extra edges (a plugin's chain) come as (earlier, later) name pairs.
"""

from __future__ import annotations

import heapq
from collections.abc import Iterable, Mapping, Sequence

from engine.errors import ScheduleError, UnknownColumnError
from engine.system import System, is_optional, target_name


def order_systems(systems: Sequence[System], chains: Iterable[tuple[str, str]] = (),
                  notes: list[str] | None = None) -> list[System]:
    """Return ``systems`` sorted by phase, then topologically by their edges.

    Within a phase, ties keep the order in which systems were added.
    ``notes`` collects one line per optional target that is absent.
    """
    by_name = {s.label(): s for s in systems}
    edges: list[tuple[System, System]] = []  # (runs first, runs second)
    for system in systems:
        for key, targets in (("after", system.after), ("before", system.before)):
            for target in targets:
                name = target_name(target)
                other = by_name.get(name)
                if other is None:
                    line = f"{system.label()} is declared {key} {name}, which is not in the world"
                    if not is_optional(target):
                        raise ScheduleError(line + " (wrap it in engine.optional(...) if it may be absent)")
                    if notes is not None:
                        notes.append(line)
                    continue
                if other is system:
                    raise ScheduleError(f"{system.label()} is declared {key} itself")
                edges.append((other, system) if key == "after" else (system, other))
    for first, second in chains:
        edges.append((by_name[first], by_name[second]))
    for first, second in edges:
        if first.phase > second.phase:
            raise ScheduleError(
                f"{second.label()} ({second.phase.name}) is declared after "
                f"{first.label()}, which runs in the later phase {first.phase.name}"
            )
    index = {s.label(): i for i, s in enumerate(systems)}
    ordered: list[System] = []
    for phase in sorted({s.phase for s in systems}):
        members = [s.label() for s in systems if s.phase == phase]
        deps = {m: [] for m in members}
        for first, second in edges:
            if first.phase == phase and second.phase == phase:
                deps[second.label()].append(first.label())
        ordered.extend(by_name[n] for n in _toposort(members, deps, index))
    return ordered


def _toposort(members: list[str], deps: Mapping[str, list[str]], index: Mapping[str, int]) -> list[str]:
    """Kahn's algorithm with declaration order as the tie break."""
    waiting = {c: len(set(deps[c])) for c in members}
    dependants: dict[str, list[str]] = {c: [] for c in members}
    for c, ds in deps.items():
        for d in set(ds):
            dependants[d].append(c)
    ready = [(index[c], c) for c in members if waiting[c] == 0]
    heapq.heapify(ready)
    out: list[str] = []
    while ready:
        _, c = heapq.heappop(ready)
        out.append(c)
        for nxt in dependants[c]:
            waiting[nxt] -= 1
            if waiting[nxt] == 0:
                heapq.heappush(ready, (index[nxt], nxt))
    if len(out) < len(members):
        raise ScheduleError(f"systems form a cycle: {' -> '.join(_find_cycle(deps, set(members) - set(out)))}")
    return out


def _find_cycle(deps: Mapping[str, list[str]], stuck: set[str]) -> list[str]:
    """Names along one cycle among the systems Kahn's algorithm could not place."""
    start = min(stuck)
    path, seen = [start], {start: 0}
    node = start
    while True:
        node = next(d for d in deps[node] if d in stuck)
        if node in seen:
            cycle = path[seen[node]:] + [node]
            return list(reversed(cycle))
        seen[node] = len(path)
        path.append(node)


def check_columns(systems: Iterable[System], declared: Iterable[str]) -> None:
    """Raise :class:`UnknownColumnError` for a read or write of an undeclared column (optional reads excepted)."""
    known = set(declared)
    for system in systems:
        required_reads = [target_name(c) for c in system.reads if not is_optional(c)]
        for access, names in (("reads", required_reads), ("writes", system.write_names())):
            missing = sorted(set(names) - known)
            if missing:
                raise UnknownColumnError(
                    f"{system.label()} {access} unknown columns {missing}; declared: {sorted(known)}"
                )
