"""How near each SIMULATE system is to the memory floor of the agent columns it declares.

The navigation crowd of :mod:`benchmarks.navigation` (``--agents``, seed 0)
walks ``--seconds`` of simulated time (20: past the start-up). Then, in
``--rounds`` rounds in one process, it takes ``--steps`` steps (each
system's own ms, :attr:`engine.world.World.timings`) and, for each system,
passes over exactly the agent columns the system declares
(:meth:`engine.system.System.read_names` and ``write_names``): every row
of a column read is read, every row of a column written is read and
written back unchanged, on the threads the world's step uses (one for a
small crowd, :mod:`engine.threads`). That pass is the system's floor:
the traffic of its columns alone, leaving out its lookups in grids and
fields (the heightmap, the flow fields, the walls, the cell list) and
all its arithmetic.

The ratio system ms / floor ms, taken within each round
(:func:`benchmarks.protocol.paired_ratio`), says where a system's time
goes. Near 1, the columns' traffic is the cost, and only fewer or smaller
columns, or passes fused across systems, can make it faster. Far above 1,
the system's own work dominates. A system that did not run in every
round (SpatialSort runs every 16 steps, the rerouting now and then) gets
its means, not a ratio; one that reads its columns only on some steps
(the rerouting, when a batch is due) comes out below 1. The passes leave
the world as it was (tested: its state hash).

    python -m benchmarks.column_floor [--agents N] [--seconds S] [--rounds R] [--steps K] [--json PATH] [--quick]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numba as nb
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.navigation import DT, build  # noqa: E402
from benchmarks.protocol import (Report, Timing, arguments, checked_crowd_rounds, crowd_rounds,  # noqa: E402
                                 paired_ratio)
from engine.system import Phase  # noqa: E402
from engine.threads import step_threads, threads_for  # noqa: E402
from engine.world import World  # noqa: E402


@nb.njit(cache=True, parallel=True)
def _read(words):
    """Read every word of ``words`` (n, k); their sum, so the reads are not left out."""
    total = 0
    for r in nb.prange(words.shape[0]):
        for b in range(words.shape[1]):
            total += words[r, b]
    return total


@nb.njit(cache=True, parallel=True)
def _write(words, mask):
    """Read and write back every word of ``words`` (n, k), xor ``mask`` (0 at run time: unchanged, but the
    compiler cannot know it, so the stores stay)."""
    for r in nb.prange(words.shape[0]):
        for b in range(words.shape[1]):
            words[r, b] ^= mask


def words_of(column: np.ndarray) -> np.ndarray:
    """A live column (n, ...) as a 2-D array of its rows' raw words: uint32 where a row is whole 4-byte words,
    else bytes."""
    if not column.flags.c_contiguous:  # a copy would be passed over, not the column
        raise ValueError("column_floor: a column must be a contiguous view of the store")
    raw = column.reshape(column.shape[0], -1).view(np.uint8)
    return raw.view(np.uint32) if raw.shape[1] % 4 == 0 else raw


def floor_ms(world: World, reads: tuple[str, ...], writes: tuple[str, ...]) -> tuple[float, float]:
    """ms of one pass over the live rows of the columns ``reads`` (read) and ``writes`` (read and written back)
    that the world has, and the MB it touches (a written column counts twice)."""
    agents = world.agents
    ms, touched = 0.0, 0
    with step_threads(agents.count, world.parallel_from):  # the threads the world's step runs its kernels on
        for name in dict.fromkeys((*reads, *writes)):
            if name not in agents:
                continue  # an optional column this world has not
            words = words_of(agents[name])
            written = name in writes
            start = time.perf_counter()
            if written:
                _write(words, words.dtype.type(0))
            else:
                _read(words)
            ms += (time.perf_counter() - start) * 1e3
            touched += words.nbytes * (2 if written else 1)
    return ms, touched / 1e6


def main(argv: list[str] | None = None) -> int:
    parser = arguments("SIMULATE's systems against the memory floor of the agent columns they declare")
    crowd_rounds(parser, agents=1_000_000, rounds=16, steps=1, steps_help="steps a round, before the passes")
    args = parser.parse_args(argv)
    checked_crowd_rounds(parser, args, quick=(2_000, 0.5, 3, 1))
    world = build(args.agents)
    for _ in range(round(args.seconds / DT)):
        world.step(DT)
    systems = [s for s in world.active_systems if s.phase == Phase.SIMULATE]
    for system in systems:  # compile the passes' kernels before the timing
        floor_ms(world, system.read_names(), system.write_names())
    own: dict[str, list[float]] = {s.label(): [] for s in systems}
    floor: dict[str, list[float]] = {s.label(): [] for s in systems}
    for _ in range(args.rounds):
        ms = dict.fromkeys(own, 0.0)
        for _ in range(args.steps):
            world.step(DT)
            for name, value in world.timings.items():
                if name in ms:
                    ms[name] += value / args.steps
        for system in systems:
            name = system.label()
            own[name].append(ms[name])
            floor[name].append(floor_ms(world, system.read_names(), system.write_names())[0])
    report = Report("benchmarks.column_floor")
    for system in systems:
        name = system.label()
        _, mb = floor_ms(world, system.read_names(), system.write_names())
        a, b = Timing(tuple(floor[name])), Timing(tuple(own[name]))
        every = min(b.samples) > 0 and min(a.samples) > 0
        ratio, low, high = paired_ratio(b, a) if every else (None, None, None)
        report.add(agents=args.agents, system=name, ms=float(np.mean(b.samples)), floor_ms=float(np.mean(a.samples)),
                   columns_mb=mb, floor_gb_s=mb / np.mean(a.samples) if np.mean(a.samples) > 0 else None,
                   ratio_over_floor=ratio, ratio_low=low, ratio_high=high,
                   columns=" ".join(dict.fromkeys((*system.read_names(), *system.write_names()))))
    threads = threads_for(world.agents.count, world.parallel_from)
    print(f"{args.agents:,} agents after {args.seconds:g} s, {args.rounds} rounds of {args.steps} step(s), "
          f"{threads} thread(s): each system's mean ms a step, the mean ms of a pass over the "
          "agent columns it declares (its floor), and their ratio within each round (median, range)")
    report.print(columns=["system", "ms", "floor_ms", "columns_mb", "floor_gb_s", "ratio_over_floor", "ratio_low",
                          "ratio_high"])
    report.write(args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
