"""Occlusion culling: frustum only, the 2.5D kd-tree and horizon, and Hi-Z, per view kind, speed beside error.

For each crowd size (1,000, 10,000 and 100,000 agents; 2,000 with
--quick) in the demo's city for that size (or ``--city PATH``; 1,000 and
10,000 share the 240 m city, and in the sparse crowd few agents hide
behind others, so its ``hidden_frac`` is nearly all the buildings'):

1. Error, against the id-buffer truth (systems/culling/truth.py): two
   worlds with the same seed hold the same crowd (3 s walked); for each of
   the four probe kinds (systems/culling/probes.py: street level, first
   floor, rooftop, orbit; ``--cameras`` seeded cameras each) one world draws
   every agent's id with no occlusion culling, the other runs each method;
   ``in_frustum`` and ``culled`` are means per camera, ``culled_frac`` the
   share of the agents in the frustum that were culled, ``hidden_frac`` the
   share that show no pixel at all (what a perfect culler could remove:
   behind buildings, behind other agents or under a pixel), and
   ``false_culls`` the culled agents that showed a pixel (summed over the
   cameras; the contract is 0).
2. Speed, in the demo's own scene (build_scene: thesis shadows, ambient
   map; the same crowd, walked 3 s) at the same cameras: the methods
   switched on one world (``CullingSettings.method``, adaptive skipping
   off), timed interleaved by the protocol (3 rounds; each round one still
   frame per camera after a warm one, to the GPU's finish), reporting per
   frame the culler's ms, VISIBILITY + DRAW ms (the selection, the gather
   and the passes: what culling changes) and whole-frame ms, and the
   speed-up of each over frustum only (median and range of the per-round
   ratios; ``culled_frac`` and ``false_culls`` beside them are those of
   the error worlds at the same cameras), and the stages beside (selection and gather, fake shadows,
   city, polygons, impostors) with the agents drawn and how many of them
   as polygons.

    python -m benchmarks.culling [--counts 1000 10000 100000] [--cameras 6] [--city PATH] [--json PATH] [--quick]
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.lighting import walk  # noqa: E402
from benchmarks.protocol import Report, arguments, interleaved, paired_ratio  # noqa: E402
from engine.city.heightmap import geometry_heightmap  # noqa: E402
from engine.city.model import City, load_city  # noqa: E402
from engine.city.procedural import make_city  # noqa: E402
from engine.gl import headless_context  # noqa: E402
from engine.system import Phase  # noqa: E402
from game.scene import SceneOptions, build_scene  # noqa: E402
from systems.culling import METHODS, CullingSettings  # noqa: E402
from systems.culling.accuracy import CullingProbe  # noqa: E402
from systems.culling.probes import KINDS, probe_cameras  # noqa: E402
from systems.navigation import NavigationPlugin  # noqa: E402
from systems.rendering import main_view  # noqa: E402

WALK_STEPS = 90
STAGES = {"select_ms": ("ImpostorSelect", "GatherInstances"), "fake_shadows_ms": ("FakeShadowSelect", "FakeShadowPass"),
          "city_pass_ms": ("CityPass",), "polygon_pass_ms": ("PolygonPass",), "impostor_pass_ms": ("ImpostorPass",)}


def city_for(n: int, path: str | None) -> tuple[City, dict]:
    """The city of the run and the scene options that make the same one."""
    if path:
        return load_city(path), {"city": Path(path)}
    size = 240.0 * math.sqrt(max(n, 10_000) / 10_000)  # the demo's size for this crowd
    return make_city(seed=SceneOptions().seed, size=size), {"city_size": size}


def errors(report: Report, n: int, city: City, cameras: dict, size: tuple[int, int]) -> dict:
    probe = CullingProbe(city, n, width=size[0], height=size[1], seed=SceneOptions().seed)
    for world in (probe.truth, probe.cull):
        walk(world, WALK_STEPS)
    out = {}
    for kind, cams in cameras.items():
        tallies = probe.measure(cams, METHODS)
        for method, t in tallies.items():
            out[kind, method] = report.add(
                table="error", agents=n, view=kind, method=method, cameras=t.cameras,
                in_frustum=t.in_frustum / t.cameras, culled=t.occluded / t.cameras, culled_frac=t.culled_frac,
                hidden_frac=t.hidden_frac, false_culls=t.false_culls)
    probe.close()
    return out


def still_frames(world, cams, stages: dict) -> float:
    """Mean ms per frame over ``cams`` (a warm frame, then a timed one each); stage ms into ``stages``."""
    view = main_view(world)
    phases = {s.label(): s.phase for s in world.active_systems}
    total = 0.0
    for cam in cams:
        view.camera.eye, view.camera.target = cam.eye.copy(), cam.target.copy()
        world.step(0.0)
        view.target.ctx.finish()  # the warm frame's rasterising done, so no method waits for it
        start = time.perf_counter()
        world.step(0.0)
        view.target.ctx.finish()
        total += (time.perf_counter() - start) * 1e3
        t = world.timings
        stages.setdefault("culling_ms", []).append(view.draw.culling_ms)
        stages.setdefault("visibility_draw_ms", []).append(
            sum(ms for name, ms in t.items() if phases.get(name) in (Phase.VISIBILITY, Phase.DRAW)))
        for stage, names in STAGES.items():
            stages.setdefault(stage, []).append(sum(t.get(name, 0.0) for name in names))
        stages.setdefault("drawn", []).append(view.draw.n_impostors + view.draw.n_polygons)
        stages.setdefault("polygons", []).append(view.draw.n_polygons)
    return total / len(cams)


def speeds(report: Report, n: int, scene: dict, cameras: dict, size: tuple[int, int], quick: bool,
           errors_by: dict) -> list[dict]:
    world = build_scene(SceneOptions(agents=n, width=size[0], height=size[1], keyframes=2 if quick else None,
                                     **scene), progress=False)[0]
    settings = world.resource(CullingSettings)
    settings.adaptive = False
    walk(world, WALK_STEPS)
    rows = []
    for kind, cams in cameras.items():
        stages: dict[str, dict[str, list[float]]] = {}

        def run(method: str):
            def frame() -> float:
                settings.method = method
                return still_frames(world, cams, stages.setdefault(method, {}))
            return frame

        for method in METHODS:
            run(method)()  # warm: programs, the Hi-Z target, the kernels
        stages.clear()
        timings = interleaved({m: run(m) for m in METHODS}, rounds=3)
        base = timings["none"]
        base_vd = float(np.median(stages["none"]["visibility_draw_ms"]))
        for method, timing in timings.items():
            ratio, low, high = paired_ratio(base, timing)
            vd = float(np.median(stages[method]["visibility_draw_ms"]))
            e = errors_by[kind, method]
            rows.append(report.add(
                table="speed", agents=n, view=kind, method=method, in_frustum=e["in_frustum"], culled=e["culled"],
                culled_frac=e["culled_frac"], false_culls=e["false_culls"],
                culling_ms=float(np.median(stages[method]["culling_ms"])), visibility_draw_ms=vd,
                frame_ms=timing.median, speedup=base_vd / vd if vd > 0 else float("nan"),
                frame_speedup=ratio, frame_speedup_low=low, frame_speedup_high=high,
                drawn=float(np.mean(stages[method]["drawn"])), polygons=float(np.mean(stages[method]["polygons"])),
                **{stage: float(np.median(stages[method][stage])) for stage in STAGES}))
    world.close()
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = arguments("occlusion culling: frustum only, 2.5D and Hi-Z, per view kind, speed beside false culls")
    parser.add_argument("--counts", type=int, nargs="+", default=[1000, 10_000, 100_000])
    parser.add_argument("--cameras", type=int, default=6, help="seeded cameras per view kind")
    parser.add_argument("--city", default=None, help="any loadable city (default: the demo's procedural one)")
    args = parser.parse_args(argv)
    size = (320, 240) if args.quick else (1024, 768)
    counts = [2000] if args.quick else args.counts
    per_kind = 2 if args.quick else args.cameras
    report = Report("benchmarks.culling")
    print(f"{size[0]} x {size[1]}, headless GL: {headless_context().info['GL_RENDERER']}, "
          f"numba threads: {numba.get_num_threads()} (the 2.5D traversal is serial; Hi-Z's test runs on all)",
          flush=True)
    rows = []
    for n in counts:
        city, scene = city_for(n, args.city)
        hm = geometry_heightmap(city, NavigationPlugin.cell)  # the navigation's own heightmap of this city
        cameras = {kind: probe_cameras(kind, per_kind, hm, city.bounds, seed=100 + k, width=size[0],
                                       height=size[1]) for k, kind in enumerate(KINDS)}
        by = errors(report, n, city, cameras, size)
        rows += speeds(report, n, scene, cameras, size, args.quick, by)
    print("\nfalse culls against the id buffer, and the share culled (of the agents in the frustum; hidden_frac: "
          "the share that shows no pixel)")
    report.print([r for r in report.rows if r["table"] == "error"],
                 ["agents", "view", "method", "cameras", "in_frustum", "culled", "culled_frac", "hidden_frac",
                  "false_culls"])
    print("\nspeed (medians per frame; speedup: VISIBILITY + DRAW of frustum only over the method's; frame_speedup: "
          "median and range of the per-round ratios of whole frames)")
    report.print(rows, ["agents", "view", "method", "culled_frac", "false_culls", "culling_ms", "visibility_draw_ms",
                        "frame_ms", "speedup", "frame_speedup", "frame_speedup_low", "frame_speedup_high"])
    print("\n   the same frames by stage (median ms, CPU side; the software rasteriser finishes part of each pass's work "
          "at the frame's end) and what was drawn (mean per frame)")
    report.print(rows, ["agents", "view", "method", "drawn", "polygons", "culling_ms", *STAGES])
    report.write(args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
