"""A varied crowd: frame time against the number of templates, atlas formats' memory against frame error, draw
order, and foot sliding.

1. Frames: for each agent count the default scene (orbit camera, the
   default hybrid) is built with 1, 4 and 8 templates (the walker; the
   mixed ``crowd``; every walker variant), equal shares, the same seed, so
   the same crowd walks in each, every world's atlas in one format
   (``--atlas``, BC2 by default: what ``auto`` picks for eight templates,
   whose RGBA8 atlas passes its 1 GiB budget); frames along the orbit are timed
   interleaved (benchmarks/protocol.py), every system and ``ctx.finish()``
   counted. ``frame_ratio_vs_one`` is the per-round ratio to 1 template.
2. Atlas formats (engine/render/atlas_formats.py): the 4-template world
   of the first count (the largest whose RGBA8 atlas loads), impostors only, one still frame per format from the
   orbit and from the street; ``memory_frac_of_rgba8`` is the bytes of the
   GPU texture arrays (every loaded level, layers padded) over RGBA8's,
   ``atlas_mb_per_template`` those bytes per template, ``psnr_db`` the frame
   against the RGBA8 frame over the pixels where either shows an agent,
   ``frame_ms`` the still frame (impostors only, median of 3, one format at
   a time: switching reloads the pages), ``load_s`` the time to compress
   (or read the compressed blocks from the bake cache) and upload.
3. Draw order: the same world and still frame with the impostors drawn by
   atlas page (default), in the thesis' state order (template, keyframe,
   view, level) and unsorted (agent order), interleaved.
4. Foot sliding: the 4-template crowd walks 10 s (300 steps, 1/30 s), then
   the ground feet's speed over the ground (engine/character/gait.py) over
   the next 2 s: every template with its own stride (the engine now)
   against one stride for all (template 0's, the engine before: one Gait);
   over every foot on the ground (respawns left out) and over the agents
   walking straight (turning < 0.5 rad/s: a body that turns pivots on its
   planted foot, which the stride cannot fix). Each stride is run twice
   on the same crowd (its motion does not read the heading): ``facing``
   ``walk``, the bodies as the engine turns them (systems/facing: to the
   way they walk), and ``bearing``, each heading set to the agent's bearing
   after every step (the way it means to walk, which the bodies faced
   before 7df8932).

    python -m benchmarks.templates [--counts 10000 100000] [--templates 1 4 8] [--frames 10]
                                   [--tables frames formats order slide] [--json PATH] [--quick]
"""

from __future__ import annotations

import itertools
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.frame import still, timed_frame  # noqa: E402
from benchmarks.protocol import Report, arguments, interleaved, paired_ratio  # noqa: E402
from engine.character.gait import foot_slide  # noqa: E402
from engine.character.procedural import CROWD, VARIANTS  # noqa: E402
from engine.city.heightmap import Heightmap  # noqa: E402
from engine.city.model import City  # noqa: E402
from engine.gl import headless_context  # noqa: E402
from engine.image_metrics import psnr  # noqa: E402
from engine.render.atlas_formats import FORMATS  # noqa: E402
from engine.render.crowd import INSTANCE_ORDERS, CrowdTemplate, RenderSettings  # noqa: E402
from engine.render.scene_gpu import SceneGPU  # noqa: E402
from game.camera_paths import CameraGuide, place  # noqa: E402
from game.scene import SceneOptions, build_scene  # noqa: E402
from systems.locomotion import Gait  # noqa: E402
from systems.rendering import main_view  # noqa: E402

WALK_STEPS, SLIDE_STEPS = 300, 60
MAX_SPEED = 15.0  # m/s: the speed column's bound; a faster displacement is a respawn
STRAIGHT = 0.5  # rad/s: agents turning slower walk straight (a turning body pivots on its planted foot)
TABLES = {  # each table's printed columns
    "frames": ["agents", "templates", "atlas", "frame_ms", "low_ms", "high_ms", "frame_ratio_vs_one", "ratio_low",
               "ratio_high"],
    "formats": ["view", "format", "templates", "memory_frac_of_rgba8", "atlas_mb_per_template", "psnr_db", "frame_ms",
                "load_s", "regions_exact"],
    "order": ["agents", "templates", "order", "frame_ms", "low_ms", "high_ms", "ratio_vs_page"],
    "slide": ["agents", "stride", "facing", "ground_feet", "slide_mean_m_s", "slide_p95_m_s", "straight_mean_m_s",
              "straight_p95_m_s", "straight_max_m_s", "turning_frac", "strides_m"],
}


def characters(templates: int) -> list[str]:
    """Character specs of a crowd of ``templates`` walker bodies: the walker; the mixed crowd; then the rest."""
    if templates == 1:
        return ["default"]
    if templates == len(CROWD):
        return ["crowd"]
    names = list(CROWD) + [v for v in VARIANTS if v not in CROWD]
    if templates > len(names):
        raise SystemExit(f"the walker has {len(names)} bodies; --templates {templates} asks for more")
    return [f"default:{v}" for v in names[:templates]]


def scene(n: int, templates: int, args, keyframes, atlas: str = "auto") -> object:
    world, _, _ = build_scene(SceneOptions(agents=n, width=args.width, height=args.height, keyframes=keyframes,
                                           character=characters(templates)), progress=False)
    world.resource(RenderSettings).atlas_format = atlas
    return world


def orbit(world, at: float) -> None:
    place(main_view(world).camera, "orbit", at, world.resource(City).bounds, CameraGuide(world.resource(Heightmap)))


def frame_rows(report: Report, n: int, worlds: dict[int, object], frames: int, atlas: str) -> None:
    for k in range(3):  # warm-up: programs, levels, caches
        for world in worlds.values():
            orbit(world, 0.1 + 0.001 * k)
            timed_frame(world)
    position = iter(range(10 ** 6))

    def frame_of(world):
        def run():
            orbit(world, 0.1 + 0.2 * (next(position) // len(worlds)) / max(frames, 1))
            return timed_frame(world)
        return run
    timings = interleaved({t: frame_of(w) for t, w in worlds.items()}, rounds=frames)
    base = timings[min(worlds)]
    for t, timing in timings.items():
        ratio, low, high = paired_ratio(timing, base)
        report.add(table="frames", agents=n, templates=t, atlas=atlas, frame_ms=timing.median, low_ms=timing.low,
                   high_ms=timing.high, frame_ratio_vs_one=ratio, ratio_low=low, ratio_high=high)


def format_rows(report: Report, world, templates: int) -> None:
    crowd = world.resource(SceneGPU).crowd
    view = main_view(world)
    for where in ("orbit", "street"):
        if where == "orbit":
            orbit(world, 0.3)
        else:
            place(view.camera, "street", 0.3, world.resource(City).bounds, CameraGuide(world.resource(Heightmap)))
        background, _ = still(world, impostors=False, polygons=False)
        frames, memory, load, ms = {}, {}, {}, {}
        for name in FORMATS:
            start = time.perf_counter()
            crowd.set_format(name)
            load[name] = time.perf_counter() - start
            memory[name] = crowd.atlas.nbytes
            frames[name], _ = still(world, activation=0.0, atlas_format=name)
            ms[name] = float(np.median([still(world, activation=0.0, atlas_format=name)[1] for _ in range(3)]))
        truth = frames["rgba8"]
        crowd.set_format(world.resource(RenderSettings).atlas_format)
        shown = (np.abs(truth - background).sum(axis=2) > 1e-6)
        for name, fmt in FORMATS.items():
            shown_here = shown | (np.abs(frames[name] - background).sum(axis=2) > 1e-6)
            report.add(table="formats", view=where, format=name, templates=templates,
                       memory_frac_of_rgba8=memory[name] / memory["rgba8"],
                       atlas_mb_per_template=memory[name] / templates / 1e6,
                       psnr_db=psnr(frames[name], truth, shown_here) if name != "rgba8" else None,
                       frame_ms=ms[name], load_s=load[name], regions_exact=fmt.max_regions)


def order_rows(report: Report, n: int, world, rounds: int, templates: int) -> None:
    orbit(world, 0.3)
    for order in INSTANCE_ORDERS:
        still(world, instance_order=order)  # warm-up
    timings = interleaved({order: (lambda o=order: still(world, instance_order=o)[1]) for order in INSTANCE_ORDERS},
                          rounds=rounds)
    base = timings["page"]
    for order, timing in timings.items():
        ratio, low, high = paired_ratio(timing, base)
        report.add(table="order", agents=n, templates=templates, order=order, frame_ms=timing.median,
                   low_ms=timing.low, high_ms=timing.high, ratio_vs_page=ratio)


def slide_rows(report: Report, n: int, args, keyframes, walk_steps: int, slide_steps: int) -> None:
    for stride, facing in itertools.product(("own", "one for all"), ("walk", "bearing")):
        world = scene(n, len(CROWD), args, keyframes)
        if stride == "one for all":
            world.insert(Gait(world.resource(Gait).per_template[0]))
        gait = world.resource(Gait)
        agents, models = world.agents, [m.model for m in world.resource(CrowdTemplate).members]

        def step():
            world.step(1 / 30)
            if facing == "bearing":
                agents["heading"] = agents["bearing"]

        for _ in range(walk_steps):
            step()
        every, straight, turning = [], [], []
        for _ in range(slide_steps):
            before = tuple(agents[c].astype(np.float64).copy() for c in ("position", "heading", "anim_phase"))
            step()
            after = tuple(agents[c].astype(np.float64) for c in ("position", "heading", "anim_phase"))
            speed = np.linalg.norm(after[0] - before[0], axis=1) * 30
            turn = np.abs(np.angle(np.exp(1j * (after[1] - before[1])))) * 30
            walking = speed <= MAX_SPEED  # faster is a respawn at a new goal, not a step
            turning.append(float(np.mean(turn[walking] > STRAIGHT)))
            for keep, out in ((walking, every), (walking & (turn <= STRAIGHT), straight)):
                rows = np.flatnonzero(keep)
                out.append(foot_slide(models, agents["template"][rows], tuple(a[rows] for a in before),
                                      tuple(a[rows] for a in after), 1 / 30))
        every, straight = np.concatenate(every), np.concatenate(straight)
        report.add(table="slide", agents=n, stride=stride, facing=facing, ground_feet=len(every),
                   slide_mean_m_s=float(every.mean()), slide_p95_m_s=float(np.percentile(every, 95)),
                   straight_mean_m_s=float(straight.mean()), straight_p95_m_s=float(np.percentile(straight, 95)),
                   straight_max_m_s=float(straight.max()), turning_frac=float(np.mean(turning)),
                   strides_m=", ".join(f"{c:.2f}" for c in (gait.per_template or (gait.cycle_length,))))
        world.close()


def main(argv: list[str] | None = None) -> int:
    parser = arguments("templates per crowd: frame time, atlas formats, draw order, foot sliding")
    parser.add_argument("--counts", type=int, nargs="+", default=[10_000, 100_000])
    parser.add_argument("--templates", type=int, nargs="+", default=[1, 4, 8])
    parser.add_argument("--frames", type=int, default=10)
    parser.add_argument("--width", type=int, default=1024)
    parser.add_argument("--height", type=int, default=768)
    parser.add_argument("--tables", nargs="+", default=list(TABLES), choices=list(TABLES),
                        help="the tables to measure (all by default)")
    parser.add_argument("--atlas", default="bc2", choices=list(FORMATS),
                        help="atlas format of every world of the frame and order tables (like with like: what "
                             "auto picks for 8 templates)")
    args = parser.parse_args(argv)
    keyframes, walk_steps, slide_steps = None, WALK_STEPS, SLIDE_STEPS
    if args.quick:
        args.counts, args.templates, args.frames, args.width, args.height, keyframes = [500], [1, 4], 3, 160, 120, 2
        walk_steps, slide_steps = 30, 10
    report = Report("benchmarks.templates")
    print(f"{args.width} x {args.height}, orbit camera, headless GL: {headless_context().info['GL_RENDERER']}")
    most = max(args.templates)
    compared = max(t for t in args.templates if t <= len(CROWD))  # the largest crowd whose RGBA8 atlas fits
    tables = set(args.tables)
    for index, n in enumerate(args.counts if tables & {"frames", "formats", "order"} else []):
        worlds = {t: scene(n, t, args, keyframes, args.atlas) for t in sorted(set(args.templates))}
        if "frames" in tables:
            frame_rows(report, n, worlds, args.frames, args.atlas)
        if index == 0 and "formats" in tables:
            format_rows(report, worlds[compared], compared)
        if "order" in tables:
            order_rows(report, n, worlds[most], max(args.frames, 3), most)
        for world in worlds.values():
            world.close()
    if "slide" in tables:
        slide_rows(report, args.counts[0], args, keyframes, walk_steps, slide_steps)
    for table, columns in TABLES.items():
        if table not in tables:
            continue
        print(f"\n{table}")
        report.print([r for r in report.rows if r["table"] == table], columns)
    report.write(args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
