"""Per-system timing tables, as printed by the demo and the benchmarks."""

from __future__ import annotations

from engine.world import World


def timing_rows(world: World) -> list[tuple[str, str, float, float]]:
    """Rows ``(system, phase, last_ms, mean_ms)`` of the active systems, in run order."""
    rows = []
    for system in world.active_systems:
        name = system.label()
        runs = world.runs.get(name, 0)
        mean = world.total_ms.get(name, 0.0) / runs if runs else 0.0
        rows.append((name, system.phase.name, world.timings.get(name, 0.0), mean))
    return rows


def format_timings(world: World) -> str:
    """A fixed-width table of :func:`timing_rows` plus the dormant systems."""
    rows = timing_rows(world)
    width = max([len("system"), *(len(r[0]) for r in rows)])
    lines = [f"{'system':<{width}}  {'phase':<10}  {'last ms':>9}  {'mean ms':>9}"]
    lines += [f"{n:<{width}}  {p:<10}  {last:>9.3f}  {mean:>9.3f}" for n, p, last, mean in rows]
    total_last = sum(r[2] for r in rows)
    total_mean = sum(r[3] for r in rows)
    lines.append(f"{'total':<{width}}  {'':<10}  {total_last:>9.3f}  {total_mean:>9.3f}")
    for name, missing in world.dormant.items():
        lines.append(f"dormant: {name} (needs {', '.join(missing)})")
    return "\n".join(lines)
