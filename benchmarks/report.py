"""One report of speed against error: every benchmark through the benchmark interface, tables and plots.

    python -m benchmarks.report --out docs/report          # the full run (about half an hour here)
    python -m benchmarks.report --quick --out out/report   # reduced sizes, under two minutes (CI smoke test)
    python -m benchmarks.report --out docs/report --only lighting   # one benchmark again, the rest as they were
    python -m benchmarks.report --out docs/report --rebuild         # no benchmark: tables and plots from the JSON

Each benchmark runs in this process with ``--json DIR/NAME.json`` (and
``--quick``), its printed tables kept in ``DIR/NAME.txt``; ``DIR/REPORT.md``
gathers the tables (from the JSON rows) under a header naming the commit,
the machine and the command, with matplotlib plots (PNG) of the trades:
image error against views per keyframe for both layouts, frame time against
image error for the rendering variants, the crowd's stuck share and progress
over a long navigation run, atlas memory against error for the texture levels,
popping over an orbit, the lighting features' costs beside the error of
the per-agent light, the shadow modes' costs beside the shadow height
map's build time against its resolution, and the atlas formats' memory
against error beside the frame time of crowds of several templates.
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks import (culling, engine_overhead, frame, impostor_bake, lighting, navigation,  # noqa: E402
                        popping, shadows, step_undo, templates, texture_groups)
from benchmarks.protocol import arguments, commit, machine  # noqa: E402
from engine.atomic import atomic_write  # noqa: E402

BENCHMARKS = (("engine_overhead", engine_overhead), ("impostor_bake", impostor_bake), ("frame", frame),
              ("popping", popping), ("texture_groups", texture_groups), ("navigation", navigation),
              ("step_undo", step_undo), ("lighting", lighting), ("shadows", shadows), ("culling", culling),
              ("templates", templates))


def run_all(out: Path, quick: bool, only: list[str] | None = None) -> dict[str, dict]:
    """Run the benchmarks (``only``: just those, the others' JSON read back from ``out``; [] runs none)."""
    results = {}
    if only is not None:
        missing = [str(out / f"{name}.json") for name, _ in BENCHMARKS
                   if name not in only and not (out / f"{name}.json").exists()]
        if missing:
            asked = f"--only {' '.join(only)}" if only else "--rebuild"
            raise SystemExit(f"{asked}: the JSON of an earlier run is missing: {', '.join(missing)}")
    for name, module in BENCHMARKS:
        if only is not None and name not in only:
            results[name] = json.loads((out / f"{name}.json").read_text())
            continue
        argv = ["--json", str(out / f"{name}.json")] + (["--quick"] if quick else [])
        if name == "popping":
            argv += ["--plot", str(out / "popping.png")]
        started = time.perf_counter()
        printed, saved = io.StringIO(), sys.argv
        sys.argv = [f"benchmarks.{name}", *argv]  # each JSON names its own command
        try:
            with contextlib.redirect_stdout(printed):
                code = module.main(argv)
        finally:
            sys.argv = saved
        (out / f"{name}.txt").write_text(printed.getvalue())
        if code != 0:
            raise SystemExit(f"benchmark {name} failed with exit code {code}")
        results[name] = json.loads((out / f"{name}.json").read_text())
        print(f"{name}: {time.perf_counter() - started:.0f} s", flush=True)
    return results


def markdown_table(rows: list[dict], skip: tuple[str, ...] = ("table",)) -> str:
    if not rows:
        return "(no rows)\n"
    columns = [c for c in dict.fromkeys(k for r in rows for k in r) if c not in skip]

    def cell(v):
        if v is None:
            return "-"
        if isinstance(v, float):
            return f"{v:.4g}"
        return str(v).replace("|", "\\|")

    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(cell(r.get(c)) for c in columns) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def plots(results: dict[str, dict], out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    made = []
    budget = [r for r in results["impostor_bake"]["rows"] if r.get("table") == "budget"]
    if budget:
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.5))
        for kind in ("LatLong", "Octahedral"):
            rows = [r for r in budget if r["layout"].startswith(kind)]
            axes[0].plot([r["views"] for r in rows], [r["psnr_db"] for r in rows], "o-", label=kind)
            axes[1].plot([r["views"] for r in rows], [r["ssim"] for r in rows], "o-", label=kind)
        axes[0].set(xlabel="views per keyframe", ylabel="mean PSNR, dB")
        axes[1].set(xlabel="views per keyframe", ylabel="mean SSIM")
        axes[0].legend()
        fig.suptitle("Impostor error against the view budget (off-sample views)")
        made.append(save(fig, out / "views_vs_error.png", plt))
    variants = [r for r in results["frame"]["rows"] if r.get("table") == "variants" and r.get("frame_ms") is not None
                and r["variant"] != "polygons only"]
    if variants:
        fig, ax = plt.subplots(figsize=(8, 4.5))
        for camera, marker in (("orbit", "o"), ("street, 6 m above an agent", "s")):
            rows = [r for r in variants if r["camera"] == camera]
            ax.scatter([r["frame_ms"] for r in rows], [r["psnr_db"] for r in rows], marker=marker, label=camera)
            for r in rows:
                ax.annotate(r["variant"], (r["frame_ms"], r["psnr_db"]), fontsize=6)
        ax.set(xlabel="frame ms (still frame, median of 3)", ylabel="PSNR against 4x4-supersampled polygons, dB",
               xscale="log", title="Frame time against image error")
        ax.legend(fontsize=7)
        made.append(save(fig, out / "frame_vs_error.png", plt))
    nav = [r for r in results["navigation"]["rows"] if "t_s" in r]
    if nav:
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.5))
        for method, agents in sorted({(r["method"], r["agents"]) for r in nav}):
            rows = sorted((r for r in nav if (r["method"], r["agents"]) == (method, agents)), key=lambda r: r["t_s"])
            label = f"{method} {agents:,}"
            axes[0].plot([r["t_s"] for r in rows], [100 * r["stuck_frac"] for r in rows], "o-", label=label)
            axes[1].plot([r["t_s"] for r in rows], [r["progress"] for r in rows], "o-", label=label)
        axes[0].set(xlabel="simulated time, s", ylabel="stuck over the last 2 s, %")
        axes[1].set(xlabel="simulated time, s", ylabel="progress along shortest paths")
        axes[0].legend(fontsize=7)
        fig.suptitle("Navigation over a long run")
        made.append(save(fig, out / "navigation.png", plt))
    memory = [r for r in results["frame"]["rows"] if r.get("table") == "atlas"]
    choices = (("level 0 only", "impostors, level 0 only", "level0_mb"),
               ("levels 0-1 (default)", "impostors only", ("level0_mb", "level1_mb")),
               ("levels 0-3", "impostors, 3 texture levels", "all_levels_mb"))
    levels = {r["variant"]: r for r in results["frame"]["rows"] if r.get("table") == "variants"
              and r["camera"] == "orbit" and r["variant"] in [key for _, key, _ in choices]}
    if len(levels) == len(choices) and memory:
        fig, ax = plt.subplots(figsize=(5, 3.5))
        for label, key, columns in choices:
            mb = sum(memory[0][c] for c in ((columns,) if isinstance(columns, str) else columns))
            ax.scatter([mb], [levels[key]["psnr_db"]], label=label)
        ax.set(xlabel="atlas MB (albedo + normal pages)", ylabel="orbit PSNR, dB", title="Memory against error")
        ax.legend(fontsize=7)
        made.append(save(fig, out / "memory_vs_error.png", plt))
    lit = results["lighting"]["rows"]
    costs = [r for r in lit if r.get("table") == "frame cost" and r["feature"] != "no lighting"]
    errors = [r for r in lit if r.get("table") == "approximation error"]
    if costs and errors:
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
        overhead_bars(axes[0], costs, "feature", "the baseline", "Cost of each lighting feature", 5)
        variants = list(dict.fromkeys(r["variant"] for r in errors))
        counts = sorted({r["lights_in_view"] for r in errors})
        width = 0.8 / len(counts)
        for k, count in enumerate(counts):
            values = [next(r["psnr_db"] for r in errors if r["variant"] == v and r["lights_in_view"] == count)
                      for v in variants]
            axes[1].bar(np.arange(len(variants)) + k * width, values, width, label=f"{count} lights in view")
        axes[1].set_xticks(np.arange(len(variants)) + width * (len(counts) - 1) / 2)
        axes[1].set_xticklabels([v.replace(", ", "\n", 1) for v in variants], fontsize=6)
        axes[1].set(ylabel="PSNR against per-fragment lights, dB", title="Error of the per-agent light")
        axes[1].legend(fontsize=7)
        made.append(save(fig, out / "lighting.png", plt))
    shade = results["shadows"]["rows"] if "shadows" in results else []
    costs = [r for r in shade if r.get("table") == "frame cost" and r["mode"] != "none"]
    builds = [r for r in shade if r.get("table") == "height map build"]
    if costs and builds:
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
        overhead_bars(axes[0], costs, "mode", "no shadows", "Cost of each shadow mode, moving crowd", 6)
        for builder in dict.fromkeys(r["builder"] for r in builds):
            mine = [r for r in builds if r["builder"] == builder]
            cells = [int(r["cells"].split("x")[0]) * int(r["cells"].split("x")[1]) for r in mine]
            axes[1].loglog(cells, [r["build_ms"] for r in mine], "o-", label=builder)
        axes[1].set(xlabel="heightmap cells", ylabel="build ms", title="Shadow height map build")
        axes[1].legend(fontsize=7)
        made.append(save(fig, out / "shadows.png", plt))
    speed = [r for r in results["culling"]["rows"] if r.get("table") == "speed"] if "culling" in results else []
    if speed:
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
        groups = list(dict.fromkeys((r["agents"], r["view"]) for r in speed))
        methods = list(dict.fromkeys(r["method"] for r in speed))
        width = 0.8 / len(methods)
        for k, method in enumerate(methods):
            mine = {(r["agents"], r["view"]): r for r in speed if r["method"] == method}
            x = np.arange(len(groups)) + k * width
            axes[0].bar(x, [100 * mine[g]["culled_frac"] for g in groups], width, label=method)
            axes[1].bar(x, [mine[g]["speedup"] for g in groups], width, label=method)
        for ax in axes:
            ax.set_xticks(np.arange(len(groups)) + width * (len(methods) - 1) / 2)
            ax.set_xticklabels([f"{v}\n{n // 1000}k" for n, v in groups], fontsize=6)
            ax.legend(fontsize=7)
        axes[0].set(ylabel="% of the agents in the frustum culled (0 false culls)", title="Occlusion culled")
        axes[1].set(ylabel="VISIBILITY + DRAW speed-up over frustum only", title="What culling saves")
        made.append(save(fig, out / "culling.png", plt))
    mix = results["templates"]["rows"] if "templates" in results else []
    formats = [r for r in mix if r.get("table") == "formats" and r["view"] == "orbit"]
    frames = [r for r in mix if r.get("table") == "frames"]
    if formats and frames:
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        for r in formats:
            psnr = r["psnr_db"] if r["psnr_db"] is not None else 60.0  # RGBA8 is the truth: drawn at the top
            axes[0].scatter([r["atlas_mb_per_template"]], [psnr], label=r["format"])
        axes[0].set(xlabel="GPU atlas MB per template", ylabel="orbit PSNR against RGBA8 frames, dB (RGBA8: 60)",
                    title="Atlas formats: memory against error")
        axes[0].legend(fontsize=7)
        for n in sorted({r["agents"] for r in frames}):
            mine = [r for r in frames if r["agents"] == n]
            axes[1].errorbar([r["templates"] for r in mine], [r["frame_ratio_vs_one"] for r in mine],
                             yerr=[[r["frame_ratio_vs_one"] - r["ratio_low"] for r in mine],
                                   [r["ratio_high"] - r["frame_ratio_vs_one"] for r in mine]], fmt="o-",
                             label=f"{n // 1000}k agents" if n >= 1000 else f"{n} agents")
        axes[1].axhline(1.3, color="grey", lw=0.6, ls="--")
        axes[1].set(xlabel="templates in the crowd", ylabel="frame time / one template", title="Varied crowds")
        axes[1].legend(fontsize=7)
        made.append(save(fig, out / "templates.png", plt))
    if (out / "popping.png").exists():
        made.append("popping.png")
    return made


def overhead_bars(ax, rows: list[dict], key: str, baseline: str, title: str, labelsize: int) -> None:
    """Horizontal bars of each row's ``overhead_frac`` (%) with its per-round range, labelled by ``key``."""
    labels = [f"{r[key]} ({r['agents'] // 1000}k, {r['view']})" for r in rows]
    middle = [100 * r["overhead_frac"] for r in rows]
    spread = [[100 * (r["overhead_frac"] - r["overhead_low_frac"]) for r in rows],
              [100 * (r["overhead_high_frac"] - r["overhead_frac"]) for r in rows]]
    ax.barh(labels, middle, xerr=spread, error_kw={"elinewidth": 0.6})
    ax.set(xlabel=f"frame time over {baseline}, % (median and range of per-round ratios)", title=title)
    ax.tick_params(axis="y", labelsize=labelsize)


def save(fig, path: Path, plt) -> str:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path.name


def write_report(results: dict[str, dict], out: Path, images: list[str], command: str, seconds: float) -> None:
    parts = [f"# Throng: speed against error\n\nCommit `{commit()}`, {machine()}; made by `{command}` in "
             f"{seconds / 60:.1f} min (with --only, the other sections are from earlier runs, with --rebuild all of "
             f"them: each names its command and commit). Every table below is a benchmark's JSON rows "
             f"({', '.join(f'`{n}.json`' for n, _ in BENCHMARKS)}, printed output in the `.txt` beside).\n"]
    for name, _ in BENCHMARKS:
        doc = results[name]
        parts.append(f"\n## {name}\n\n`{doc['command']}` ({doc['seconds']:.0f} s, commit `{doc['commit']}`)\n")
        tables = {}
        for row in doc["rows"]:
            tables.setdefault(row.get("table", ""), []).append(row)
        for table, rows in tables.items():
            if table:
                parts.append(f"\n### {table}\n")
            parts.append("\n" + markdown_table(rows))
    parts.append("\n## Plots\n\n" + "\n".join(f"![{name}]({name})" for name in images) + "\n")
    with atomic_write(out / "REPORT.md") as handle:
        handle.write("".join(parts).encode())


def main(argv: list[str] | None = None) -> int:
    parser = arguments("every benchmark, one report with plots")
    parser.add_argument("--out", type=Path, default=Path("out/report"))
    parser.add_argument("--only", nargs="+", choices=[name for name, _ in BENCHMARKS], metavar="NAME",
                        help="run just these benchmarks; the report takes the others from the JSON in --out")
    parser.add_argument("--rebuild", action="store_true",
                        help="run no benchmark: rebuild the tables and plots from the JSON in --out (after a "
                             "benchmark was run on its own with --json there)")
    args = parser.parse_args(argv)
    if args.rebuild and args.only:
        parser.error("--rebuild runs no benchmark: leave out --only")
    args.out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    results = run_all(args.out, args.quick, [] if args.rebuild else args.only)
    images = plots(results, args.out)
    command = "python -m benchmarks.report " + " ".join(argv if argv is not None else sys.argv[1:])
    write_report(results, args.out, images, command, time.perf_counter() - started)
    print(f"wrote {args.out / 'REPORT.md'} with {len(images)} plots")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
