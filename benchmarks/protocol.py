"""The interface and measurement protocol every ``benchmarks/`` script follows.

- :func:`arguments` gives a parser with ``--json PATH`` (write the rows) and
  ``--quick`` (reduced sizes, for CI smoke tests).
- A :class:`Report` collects rows of ``{column: value}`` with snake_case
  column names carrying their unit (``frame_ms``, ``overhead_frac``,
  ``psnr_db``); the printed table and the JSON use the same names. The JSON
  is ``{"command", "commit", "machine", "rows"}``, written atomically.
- :func:`interleaved` times variants A, B, A, B, ... (at least 3 rounds)
  and reports each one's median and spread (min..max); :func:`differs`
  says whether two medians differ by more than the spreads allow, so a
  difference inside the noise is reported as none; :func:`paired_ratio`
  gives the median and range of the per-round ratio of two variants.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from engine.atomic import atomic_write  # noqa: E402
from engine.jsonio import dumps  # noqa: E402


def arguments(description: str) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--json", type=Path, metavar="PATH", help="write the rows as JSON to PATH")
    parser.add_argument("--quick", action="store_true", help="reduced sizes (CI smoke test)")
    return parser


def crowd_rounds(parser: argparse.ArgumentParser, agents: int, rounds: int, steps: int, steps_help: str) -> None:
    """The options of a navigation crowd walked, then timed in rounds of steps: ``--agents``, ``--seconds``,
    ``--rounds`` and ``--steps`` (check them with :func:`checked_crowd_rounds`)."""
    parser.add_argument("--agents", type=int, default=agents)
    parser.add_argument("--seconds", type=float, default=20.0,
                        help="simulated time walked before the timing (20: past the start-up)")
    parser.add_argument("--rounds", type=int, default=rounds)
    parser.add_argument("--steps", type=int, default=steps, help=steps_help)


def checked_crowd_rounds(parser: argparse.ArgumentParser, args: argparse.Namespace,
                         quick: tuple[int, float, int, int]) -> None:
    """:func:`crowd_rounds`' options, set to ``quick`` (agents, seconds, rounds, steps) with ``--quick``; sizes out of
    range are refused (``parser.error``)."""
    if args.quick:
        args.agents, args.seconds, args.rounds, args.steps = quick
    if args.agents < 1 or not args.seconds >= 0 or args.rounds < 3 or args.steps < 1:
        parser.error("--agents and --steps must be at least 1, --seconds at least 0 and --rounds at least 3")


@dataclass(frozen=True)
class Timing:
    """Interleaved timings of one variant (ms): median and spread."""

    samples: tuple[float, ...]

    @property
    def median(self) -> float:
        return float(np.median(self.samples))

    @property
    def low(self) -> float:
        return float(min(self.samples))

    @property
    def high(self) -> float:
        return float(max(self.samples))

    @property
    def spread(self) -> float:
        return self.high - self.low


def interleaved(variants: dict[str, Callable[[], float]], rounds: int = 3) -> dict[str, Timing]:
    """Run each variant once per round, in the same order every round; each call returns its ms."""
    if rounds < 3:
        raise ValueError("the protocol needs at least 3 interleaved rounds")
    samples: dict[str, list[float]] = {name: [] for name in variants}
    for _ in range(rounds):
        for name, run in variants.items():
            samples[name].append(float(run()))
    return {name: Timing(tuple(values)) for name, values in samples.items()}


def differs(a: Timing, b: Timing) -> bool:
    """Whether the medians differ by more than the larger of the two spreads."""
    return abs(a.median - b.median) > max(a.spread, b.spread)


def paired_ratio(new: Timing, base: Timing) -> tuple[float, float, float]:
    """Median, min and max over the rounds of ``new / base`` taken within each round.

    Interleaved variants run next to each other in every round, so the
    ratio inside a round cancels the host's slow drift that widens the
    spread of either variant alone.
    """
    ratios = np.asarray(new.samples) / np.asarray(base.samples)
    return float(np.median(ratios)), float(ratios.min()), float(ratios.max())


def ratio_text(new: Timing, base: Timing) -> str:
    """``new / base`` as text, or "same" when the difference is inside the spread."""
    return f"{new.median / base.median:.3f}" if differs(new, base) else "same (within spread)"


def commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).resolve().parent.parent)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                               text=True, timeout=5, cwd=Path(__file__).resolve().parent.parent).stdout.strip()
        return out.stdout.strip() + ("+changes" if dirty else "") if out.returncode == 0 else "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def machine() -> str:
    return f"{platform.machine()}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, " \
           f"Python {platform.python_version()}"


class Report:
    """Rows of one benchmark run, printed as a table and written as JSON."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.command = " ".join(["python -m " + name, *sys.argv[1:]])
        self.rows: list[dict] = []
        self.started = time.perf_counter()
        self.commit = commit()  # the code that runs, before the run writes its own tracked outputs (plots)

    def add(self, **row: object) -> dict:
        self.rows.append(row)
        return row

    def table(self, rows: list[dict] | None = None, columns: list[str] | None = None) -> str:
        rows = self.rows if rows is None else rows
        if not rows:
            return "(no rows)"
        columns = columns or list(dict.fromkeys(k for r in rows for k in r))
        cells = [[_cell(r.get(c)) for c in columns] for r in rows]
        widths = [max(len(c), *(len(row[i]) for row in cells)) for i, c in enumerate(columns)]
        lines = ["  ".join(c.rjust(w) for c, w in zip(columns, widths))]
        lines += ["  ".join(v.rjust(w) for v, w in zip(row, widths)) for row in cells]
        return "\n".join(lines)

    def print(self, rows: list[dict] | None = None, columns: list[str] | None = None) -> None:
        print(self.table(rows, columns), flush=True)

    def write(self, path: Path | None) -> None:
        if path is None:
            return
        document = {"command": self.command, "commit": self.commit, "machine": machine(),
                    "seconds": time.perf_counter() - self.started, "rows": self.rows}
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        with atomic_write(path) as handle:
            handle.write(dumps(document).encode())  # a missing figure (NaN) is null


def _cell(value: object) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.4g}" if abs(value) < 1e4 else f"{value:.0f}"
    return str(value)

