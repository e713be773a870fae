"""Shadows: each mode's frame time beside no shadows, the shadow height map's build, the cascades, the error.

1. Frame cost, at each crowd size (10,000 and 30,000 agents in the default
   city; 1,000 with --quick), orbit and street view, the sun at 17:30 solar
   time on 21 June in Paris (azimuth 281, elevation 22 degrees: long
   shadows): four worlds built alike and walked alike (same seed, 3 s of
   steps, so the same crowd) - no shadows (the baseline), thesis, shadowmap,
   hybrid - then *moving* frames (dt 1/30, every world stepped the same
   number of times, so the crowds stay equal), timed interleaved by the
   protocol (7 rounds, 3 with --quick, each the median of 5 frames; the
   overhead is the median and range of the per-round ratios to no shadows),
   beside each stage's median ms (the shadow systems, the caster pass, the
   fake shadows' pass, the city and crowd passes).
2. The shadow height map's build time against its resolution (256^2 to
   2048^2 cells of 0.5 m in procedural cities; 128^2, 256^2 with --quick):
   the CPU sweep (numba, its thread count stated) and the GPU shadow
   volumes (read back), median of 5 after a warm-up, and the two builds'
   agreement (share of cells within the tolerance of
   engine.city.shadow_height.agreement).
3. Cascades: the shadow-map texel size per cascade in the orbit and the
   street view of the first crowd (m per texel across the sun's view, and
   on the street: divided by sin(elevation)), and the texels a side each
   uses (no finer than the camera's pixels there), for the default
   2 x 2048^2 and for 1 and 3 cascades.
4. Error, against independent truths:
   - city on crowd: agents spawned over the city and walked for 10 s, their
     coverage (the shipped ShadowCoverage, on the CPU-swept map and on the
     GPU-built one, exact at cell centres) against rays from points
     every 5 cm up each agent's axis on the exact prisms
     (engine.city.shadow_height.coverage_of_prisms): ``coverage_error``
     (mean absolute covered fraction), ``misclassified_frac`` (uncovered /
     partial / full with the 0.05 / 0.95 bounds), ``shadow_line_cm`` (mean
     over the truly partial agents), at heightmap cells of 0.25, 0.5 and 1 m,
     for the sunset sun and a 45-degree sun from the south-west;
   - city on ground: a top view at 0.25 m per pixel, shadowed ground pixels
     against the exact prisms' shadows (``ground_iou``), per mode;
   - crowd shadows on the ground: the same top view over a crowd, shadowmap
     mode with impostors as casters against polygons as casters
     (``crowd_shadow_iou``, shadowed pixels).

    python -m benchmarks.shadows [--counts 10000 30000] [--json PATH] [--quick]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.lighting import set_camera, walk  # noqa: E402
from benchmarks.protocol import Report, arguments, differs, interleaved, paired_ratio  # noqa: E402
from engine.city.heightmap import points_in_polygon, rasterise_footprints  # noqa: E402
from engine.city.model import City  # noqa: E402
from engine.city.procedural import make_city  # noqa: E402
from engine.city.shadow_height import (agreement, render_shadow_heights, shadow_top_of_prisms,  # noqa: E402
                                       sweep_shadow_heights)
from engine.gl import headless_context  # noqa: E402
from engine.render.crowd import RenderSettings  # noqa: E402
from engine.render.frame import Views  # noqa: E402
from engine.render.lighting import Sunlight  # noqa: E402
from engine.render.shadow_gpu import ShadowSettings, fit_cascades  # noqa: E402
from engine.render.sun_position import angles_of, direction_from_angles, solar_direction  # noqa: E402
from engine.render.view import OrthoCamera  # noqa: E402
from game.scene import SceneOptions, build_scene  # noqa: E402
from systems.rendering import main_view  # noqa: E402
from systems.shadow_coverage.accuracy import coverage_accuracy  # noqa: E402
from systems.shadows import SHADOW_SYSTEMS, shadow_receivers  # noqa: E402

SUN_TIME = "17:30"
MODES = ("none", "thesis", "shadowmap", "hybrid")
STAGES = {"shadow_systems_ms": SHADOW_SYSTEMS, "caster_pass_ms": ("ShadowCasterPass",),
          "fake_pass_ms": ("FakeShadowPass",), "city_pass_ms": ("CityPass",), "polygon_pass_ms": ("PolygonPass",),
          "impostor_pass_ms": ("ImpostorPass",)}


def moving_ms(world, frames: int, stages: dict[str, list[float]]) -> float:
    """Median ms of ``frames`` frames of 1/30 s each, to the GPU's finish; per-stage ms into ``stages``."""
    target, times = main_view(world).target, []
    for _ in range(frames):
        start = time.perf_counter()
        world.step(1 / 30)
        target.ctx.finish()
        times.append((time.perf_counter() - start) * 1e3)
        for stage, systems in STAGES.items():
            stages.setdefault(stage, []).append(sum(world.timings.get(name, 0.0) for name in systems))
    return float(np.median(times))


def frame_costs(report: Report, n: int, size: tuple[int, int], quick: bool, rounds: int) -> tuple[list, dict]:
    common = dict(agents=n, width=size[0], height=size[1], keyframes=2 if quick else None, sun_time=SUN_TIME)
    worlds = {mode: build_scene(SceneOptions(shadows=mode, **common), progress=False)[0] for mode in MODES}
    for world in worlds.values():
        walk(world, 90)  # the same seed and steps: the same crowd in every world
    rows = []
    for view in ("orbit", "street"):
        stages: dict[str, dict[str, list[float]]] = {}
        for world in worlds.values():
            set_camera(world, view)
            moving_ms(world, 2, {})  # warm: programs, buffers, maps

        def run(mode: str):
            return lambda: moving_ms(worlds[mode], 5, stages.setdefault(mode, {}))

        timings = interleaved({mode: run(mode) for mode in MODES}, rounds=rounds)
        base = timings["none"]
        for mode, timing in timings.items():
            ratio, low, high = paired_ratio(timing, base)
            rows.append(report.add(
                table="frame cost", agents=n, view=view, mode=mode, frame_ms=timing.median, spread_ms=timing.spread,
                overhead_frac=ratio - 1.0, overhead_low_frac=low - 1.0, overhead_high_frac=high - 1.0,
                significant=differs(timing, base) if mode != "none" else False,
                **{stage: float(np.median(ms)) for stage, ms in stages[mode].items()}))
    return rows, worlds


def build_costs(report: Report, sides: tuple[int, ...]) -> list[dict]:
    rows, sun = [], solar_direction(17.5)
    ctx = headless_context()
    for side in sides:
        city = make_city(seed=0, size=side * 0.5)
        hm = rasterise_footprints(city, 0.5)
        builders = {"cpu sweep": lambda: sweep_shadow_heights(hm, sun),
                    "gpu shadow volumes": lambda: render_shadow_heights(city, hm, sun, ctx)}
        built = {name: build() for name, build in builders.items()}  # warm: the kernel's compile, the program
        share, mean = agreement(built["cpu sweep"], built["gpu shadow volumes"])
        for name, build in builders.items():
            times = []
            for _ in range(5):
                start = time.perf_counter()
                build()
                times.append((time.perf_counter() - start) * 1e3)
            rows.append(report.add(table="height map build", builder=name, cells=f"{hm.shape[1]}x{hm.shape[0]}",
                                   threads=numba.get_num_threads() if name == "cpu sweep" else "-",
                                   build_ms=float(np.median(times)), agreement_frac=share, mean_difference_m=mean))
    return rows


def cascade_texels(report: Report, world) -> list[dict]:
    rows = []
    sun = world.resource(Sunlight).direction
    elevation = max(float(sun[1]), 1e-3)
    for view in ("orbit", "street"):
        set_camera(world, view)
        receivers = shadow_receivers(world, False, sun)  # hybrid: the crowd receives from the maps
        for count, size in ((1, 2048), (2, 2048), (3, 2048), (1, 4096)):
            fits = fit_cascades(main_view(world).camera, sun, receivers, float(receivers[1, 1]), size, count,
                                ShadowSettings().split_lambda)
            for k, (camera, split) in enumerate(fits):
                texel = 0.0 if camera is None else 2 * camera.half_height / camera.height
                rows.append(report.add(table="cascades", view=view, cascades=count, map_texels=size, cascade=k,
                                       up_to_m=split, texels_used=0 if camera is None else camera.height,
                                       texel_m=texel, street_texel_m=texel / elevation,
                                       covers_m=0.0 if camera is None else 2 * camera.half_height))
    return rows


def coverage_errors(report: Report, cells: tuple[float, ...], n: int, size: float) -> list[dict]:
    rows = []
    city = make_city(seed=0, size=size)
    for sun_name, sun in (("17:30 (az 281, el 22)", solar_direction(17.5)),
                          ("az 225, el 45", direction_from_angles(225.0, 45.0))):
        for builder in ("cpu", "gpu"):
            for cell in cells:
                rows.append(report.add(table="coverage error", sun=sun_name, builder=builder, cell_m=cell, agents=n,
                                       **coverage_accuracy(city, sun, n, cell, builder=builder)))
    return rows


def top_down(world, x0: float, z0: float, side: float, pixels: int) -> None:
    view = main_view(world)
    view.camera = OrthoCamera(eye=np.array([x0 + side / 2, 300.0, z0 + side / 2]),
                              target=np.array([x0 + side / 2, 0.0, z0 + side / 2]), up=np.array([0.0, 0.0, -1.0]),
                              half_height=side / 2, width=pixels, height=pixels, near=1.0, far=600.0)


def luminance(image: np.ndarray) -> np.ndarray:
    return image.astype(np.float64) @ [0.2126, 0.7152, 0.0722]


def ground_errors(report: Report, quick: bool) -> list[dict]:
    """Building shadows on the ground (per mode) and the crowd's shadows (impostor against polygon casters)."""
    rows, side = [], 60.0 if quick else 120.0
    pixels = int(side / 0.25)
    x0 = z0 = -side / 2
    px, pz = np.meshgrid(x0 + (np.arange(pixels) + 0.5) * 0.25, z0 + (np.arange(pixels) + 0.5) * 0.25)
    points = np.c_[px.ravel(), pz.ravel()]
    sun = solar_direction(17.5)
    common = dict(width=pixels, height=pixels, city_size=side, ambient_map=False, sun_time=SUN_TIME,
                  keyframes=2 if quick else None)
    city = make_city(seed=SceneOptions().seed, size=side)  # the scene's own procedural city
    roof = np.zeros(len(points), bool)
    for ring in city.footprints:
        roof |= points_in_polygon(points[:, 0], points[:, 1], ring)
    truth = shadow_top_of_prisms(city.footprints, city.heights, points, sun) > 0.01

    def shadowed(world) -> np.ndarray:
        s = world.resource(Sunlight)
        lit = 0.52 * 255 * (luminance(s.ambient[None]) + luminance(s.direct[None]) * s.direction[1])
        dark = 0.52 * 255 * luminance(s.ambient[None])
        return luminance(main_view(world).target.read()).ravel() < (lit + dark) / 2

    for mode in ("thesis", "shadowmap", "hybrid"):
        world = build_scene(SceneOptions(agents=0, shadows=mode, **common), progress=False)[0]
        assert np.array_equal(world.resource(City).heights, city.heights)
        top_down(world, x0, z0, side, pixels)
        world.step(0.0)
        got = shadowed(world)
        a, b = got[~roof], truth[~roof]
        rows.append(report.add(table="ground error", case="buildings on the ground", mode=mode,
                               ground_iou=float((a & b).sum() / max((a | b).sum(), 1)), pixel_m=0.25))
        world.close()
    crowd = {}
    for casters in ("impostors", "polygons"):
        world = build_scene(SceneOptions(agents=300 if quick else 1500, shadows="shadowmap", **common),
                            progress=False)[0]
        settings = world.resource(ShadowSettings)
        settings.polygon_casters = casters == "polygons"
        for view in world.resource(Views):
            if view.name.startswith("sun"):
                view.polygons = settings.polygon_casters
        render = world.resource(RenderSettings)
        render.activation = 1e4 if casters == "polygons" else 12.0  # in the sun's views: every caster a polygon
        walk(world, 30)
        top_down(world, x0, z0, side, pixels)
        main_view(world).polygons = False  # the camera shows no agent (impostors off): only their shadows
        render.impostors, render.polygons = False, True
        world.step(0.0)
        crowd[casters] = shadowed(world) & ~roof & ~truth  # off the buildings' shadows
        world.close()
    a, b = crowd["impostors"], crowd["polygons"]
    rows.append(report.add(table="ground error", case="the crowd's shadows", mode="shadowmap",
                           ground_iou=float((a & b).sum() / max((a | b).sum(), 1)), pixel_m=0.25,
                           crowd_shadow_iou=float((a & b).sum() / max((a | b).sum(), 1))))
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = arguments("shadows: each mode against no shadows, the height map's build, cascades, error")
    parser.add_argument("--counts", type=int, nargs="+", default=[10_000, 30_000])
    args = parser.parse_args(argv)
    size = (320, 240) if args.quick else (1024, 768)
    counts = [1000] if args.quick else args.counts
    report = Report("benchmarks.shadows")
    azimuth, elevation = angles_of(solar_direction(17.5))
    print(f"{size[0]} x {size[1]}, headless GL: {headless_context().info['GL_RENDERER']}, "
          f"numba threads: {numba.get_num_threads()}; sun {SUN_TIME} (azimuth {azimuth:.0f}, elevation "
          f"{elevation:.0f} degrees)", flush=True)
    cost_rows, cascade_rows = [], []
    for k, n in enumerate(counts):
        rows, worlds = frame_costs(report, n, size, args.quick, 3 if args.quick else 7)
        cost_rows += rows
        if k == 0:
            cascade_rows = cascade_texels(report, worlds["hybrid"])
        for world in worlds.values():
            world.close()
    build_rows = build_costs(report, (128, 256) if args.quick else (256, 512, 1024, 2048))
    coverage_rows = coverage_errors(report, (0.25, 0.5, 1.0), 600 if args.quick else 4000,
                                    100.0 if args.quick else 240.0)
    ground_rows = ground_errors(report, args.quick)
    print("\n1. frame cost of each mode, moving crowd (interleaved; median of 5 frames each; overhead: median and "
          "range over the rounds of the ratio to no shadows, taken within each round)")
    report.print(cost_rows, ["agents", "view", "mode", "frame_ms", "spread_ms", "overhead_frac", "overhead_low_frac",
                             "overhead_high_frac", "significant"])
    print("\n   the same frames by stage (median ms per frame, CPU side; a software rasteriser finishes part of each "
          "pass's work at the frame's end)")
    report.print(cost_rows, ["agents", "view", "mode", *STAGES])
    print("\n2. shadow height map build against resolution (median of 5 after a warm-up)")
    report.print(build_rows, ["builder", "cells", "threads", "build_ms", "agreement_frac", "mean_difference_m"])
    print("\n3. shadow-map cascades: texel size (m across the sun's view; on the street: / sin(elevation))")
    report.print(cascade_rows, ["view", "cascades", "map_texels", "cascade", "up_to_m", "texels_used", "texel_m",
                                "street_texel_m", "covers_m"])
    print("\n4. error: the buildings' shadow on the crowd against rays on the exact prisms")
    report.print(coverage_rows, ["sun", "builder", "cell_m", "agents", "coverage_error", "misclassified_frac",
                                 "shadow_line_cm", "partial_frac"])
    print("\n   shadows on the ground against the exact prisms' shadows (IoU of shadowed ground pixels), and the "
          "crowd's shadows with impostor casters against polygon casters")
    report.print(ground_rows, ["case", "mode", "pixel_m", "ground_iou"])
    report.write(args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
