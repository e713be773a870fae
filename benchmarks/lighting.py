"""Lighting: each feature's frame time beside the same frame without it, the gather, the ambient map, the error.

1. Frame cost, at each crowd size (10,000 and 100,000 agents in the
   default city), orbit and street view: three worlds built alike and
   walked alike (same seed, 3 s of steps, so the same crowd; then still
   frames, dt = 0, every phase run, so the crowd stays the same while the
   variants take turns) - no lighting plugin (the baseline), the ambient
   map only, point lights only - timed interleaved by the protocol (7
   rounds, each the median of 5 frames; the overhead is the median of the
   ratios taken within each round, with their range, since the host's
   drift between rounds is larger than the costs measured; and each
   stage's median ms, the steadier figure here).
   On the crowd (the thesis' measure; the city unlit by them): approximate
   lights (flat, one intensity per agent) with 10, 100 and 10,000 lights of
   16 m range spread over the streets, per-pixel lighting (100 lights,
   against flat in the same world) and the ambient lookup; then what
   lighting the city per fragment adds to each (sky map, 100 lamps), each
   as a fraction over the baseline named in its row.
2. The gather alone: 10,000 lights of 8, 16 and 32 m range (Kc = 1,
   Kl = 0, Kq for the range) spread over the largest crowd's city, for its
   agents, at numba's thread count (stated): binning and summing, median of
   20 runs after a warm-up.
3. The ambient map: build time at 512^2, 1024^2 and 2048^2 cells x 16
   directions (procedural cities at 0.5 m cells), and its error against
   rays cast on the exact building prisms at random open ground points
   (engine.city.sky_view.sky_view_of_prisms, no grid).
4. Image error of the approximation, street view at night: the truth is
   the polygons lit per fragment by every light (``polygon_lamps_per_fragment``)
   at 4 x 4 samples per pixel; against it, the engine's frame (impostors
   beyond the activation distance, one light evaluation per agent with its
   key light per pixel), the same flat, and polygons with the per-agent
   light (the lighting approximation without the impostor error). PSNR/SSIM
   over the agents' pixels, with 10 and with 1,000 lights in view; the most
   lights in one city tile is printed (the city evaluates at most 256).

    python -m benchmarks.lighting [--counts 10000 100000] [--json PATH] [--quick]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.frame import still, supersampled  # noqa: E402
from benchmarks.protocol import Report, arguments, differs, interleaved, paired_ratio  # noqa: E402
from engine.city.heightmap import Heightmap, rasterise_footprints  # noqa: E402
from engine.city.model import City  # noqa: E402
from engine.city.procedural import make_city  # noqa: E402
from engine.city.sky_view import sky_view_factor, sky_view_of_prisms  # noqa: E402
from engine.gl import headless_context  # noqa: E402
from engine.image_metrics import psnr, ssim  # noqa: E402
from engine.render.light_grid import LightBins  # noqa: E402
from engine.render.crowd import RenderSettings  # noqa: E402
from engine.render.lighting import Sunlight  # noqa: E402
from engine.render.lighting_gpu import LightingGPU, LightingSettings  # noqa: E402
from engine.render.lights import PointLights, attenuation_for_range  # noqa: E402
from game.camera_paths import CameraGuide, place  # noqa: E402
from game.night import NIGHT_SUN, add_street_lamps  # noqa: E402
from game.scene import SceneOptions, build_scene  # noqa: E402
from systems.lighting import LIGHTING_SYSTEMS  # noqa: E402
from systems.navigation import Walkable  # noqa: E402
from systems.point_lights import gather  # noqa: E402
from systems.rendering import main_view  # noqa: E402

LIGHT_COUNTS = (10, 100, 10_000)
WALK_STEPS = 90  # 3 s of walking before the frames are timed
RANGE = 16.0  # m


def ground_points(world, n: int, rng, centre=None, radius=None) -> np.ndarray:
    """``n`` random walkable ground points (n, 3), optionally within ``radius`` of ``centre`` (x, z)."""
    hm, walkable = world.resource(Heightmap), world.resource(Walkable).mask
    xs, zs = hm.centres()
    cells = np.flatnonzero(walkable.ravel())
    x, z = xs[cells % hm.shape[1]], zs[cells // hm.shape[1]]
    if centre is not None:
        near = np.hypot(x - centre[0], z - centre[1]) < radius
        x, z = x[near], z[near]
    pick = rng.choice(len(x), size=n, replace=len(x) < n)
    return np.stack([x[pick], np.zeros(n), z[pick]], axis=1)


def lamps(world, count: int, rng, centre=None, radius=None, reach: float = RANGE, diffuse: float = 2.0) -> None:
    lights = world.resource(PointLights)
    lights.clear()
    if count:
        at = ground_points(world, count, rng, centre, radius) + [0.0, 4.0, 0.0]
        lights.add(at, colour=rng.uniform(0.5, 1.0, (count, 3)), ambient=0.1, diffuse=diffuse, kc=1.0, kl=0.0,
                   kq=attenuation_for_range(reach))


STAGES = {"lighting_ms": LIGHTING_SYSTEMS, "gather_instances_ms": ("GatherInstances",), "city_pass_ms": ("CityPass",),
          "polygon_pass_ms": ("PolygonPass",), "impostor_pass_ms": ("ImpostorPass",)}


def walk(world, steps: int) -> None:
    """Simulate ``steps`` steps of 1/30 s with nothing drawn (the crowd leaves its spawn state)."""
    render = world.resource(RenderSettings)
    saved = render.impostors, render.polygons
    render.impostors = render.polygons = False
    for _ in range(steps):
        world.step(1 / 30)
    render.impostors, render.polygons = saved


def still_ms(world) -> float:
    """One frame of the current crowd (dt = 0: every phase runs, nothing moves), to the GPU's finish."""
    target = main_view(world).target
    start = time.perf_counter()
    world.step(0.0)
    target.ctx.finish()
    return (time.perf_counter() - start) * 1e3


def frames_ms(world, frames: int = 5, stages: dict[str, list[float]] | None = None) -> float:
    """Median ms of ``frames`` still frames; each one's per-stage ms (STAGES, the world's timings) into ``stages``."""
    times = []
    for _ in range(frames):
        times.append(still_ms(world))
        if stages is not None:
            for stage, systems in STAGES.items():
                stages.setdefault(stage, []).append(sum(world.timings.get(name, 0.0) for name in systems))
    return float(np.median(times))


def set_camera(world, view: str) -> None:
    camera = main_view(world).camera
    if view == "orbit":
        place(camera, "orbit", 0.1, world.resource(City).bounds, CameraGuide(world.resource(Heightmap)))
    else:
        agent = world.agents["position"][world.agents.count // 2].astype(np.float64)
        camera.eye, camera.target = agent + [0.0, 6.0, 0.0], agent + [8.0, 0.0, 8.0]


def frame_costs(report: Report, n: int, size: tuple[int, int], quick: bool, rounds: int) -> list[dict]:
    common = dict(agents=n, width=size[0], height=size[1], keyframes=2 if quick else None)
    worlds = {"none": build_scene(SceneOptions(ambient_map=False, **common), progress=False)[0],
              "ambient": build_scene(SceneOptions(ambient_map=True, **common), progress=False)[0],
              "lamps": build_scene(SceneOptions(ambient_map=False, point_lights=True, **common), progress=False)[0]}
    for world in worlds.values():
        walk(world, WALK_STEPS)  # the same seed and steps: the same crowd in every world
    rows = []
    for view in ("orbit", "street"):
        for world in worlds.values():
            set_camera(world, view)
            frames_ms(world, 2)  # warm: programs, buffers
        state = {"count": None}
        stages: dict[str, dict[str, list[float]]] = {}

        def run(name: str, count: int | None = None, **switches):
            world = worlds[name]

            def go():
                if count is not None and state["count"] != count:
                    lamps(world, count, np.random.default_rng(count))
                    state["count"] = count
                for key, value in switches.items():
                    setattr(world.resource(LightingSettings), key, value)
                still_ms(world)  # the first frame after a change rebins and uploads
                return frames_ms(world, stages=stages.setdefault(id(go), {}))
            return go

        variants = {"no lighting": run("none"),
                    "ambient lookup (crowd)": run("ambient", city=False),
                    "ambient map (crowd and city)": run("ambient", city=True)}
        for count in LIGHT_COUNTS:
            variants[f"{count} lights, flat (crowd)"] = run("lamps", count, per_pixel=False, city=False)
        variants["100 lights, per-pixel (crowd)"] = run("lamps", 100, per_pixel=True, city=False)
        variants["100 lights, flat (crowd and city)"] = run("lamps", 100, per_pixel=False, city=True)
        timings = interleaved(variants, rounds=rounds)  # the baseline's row: ratio 1 by construction
        base = timings["no lighting"]
        against = {"100 lights, per-pixel (crowd)": "100 lights, flat (crowd)",
                   "100 lights, flat (crowd and city)": "100 lights, flat (crowd)",
                   "ambient map (crowd and city)": "ambient lookup (crowd)"}
        for label, timing in timings.items():
            baseline = against.get(label, "no lighting")
            reference = timings[baseline]
            ratio, low, high = paired_ratio(timing, reference)
            per_stage = {stage: float(np.median(ms)) for stage, ms in stages[id(variants[label])].items()}
            rows.append(report.add(
                table="frame cost", agents=n, view=view, feature=label, frame_ms=timing.median,
                spread_ms=timing.spread, baseline=baseline, overhead_frac=ratio - 1.0,
                overhead_low_frac=low - 1.0, overhead_high_frac=high - 1.0, **per_stage,
                significant=differs(timing, reference) if label != baseline else False))
    lit = worlds["lamps"]
    positions, bounds = lit.agents["position"].copy(), lit.resource(City).bounds
    for world in worlds.values():
        world.close()
    return rows, positions, bounds


def gather_costs(report: Report, positions: np.ndarray, bounds: np.ndarray, count: int) -> list[dict]:
    rng = np.random.default_rng(7)
    n = len(positions)
    out = [np.zeros((n, 3), np.float32) for _ in range(3)]
    rows = []
    for reach in (8.0, 16.0, 32.0):
        lights = PointLights()
        lights.add(np.stack([rng.uniform(bounds[0], bounds[2], count), np.full(count, 4.0),
                             rng.uniform(bounds[1], bounds[3], count)], axis=1), kc=1.0, kl=0.0,
                   kq=attenuation_for_range(reach))
        bins = LightBins(lights)
        gather(positions, 0.9, bins, *out)
        bin_ms, gather_ms = [], []
        for _ in range(20):
            start = time.perf_counter()
            bins = LightBins(lights)
            middle = time.perf_counter()
            gather(positions, 0.9, bins, *out)
            end = time.perf_counter()
            bin_ms.append((middle - start) * 1e3)
            gather_ms.append((end - middle) * 1e3)
        rows.append(report.add(table="gather", lights=count, agents=n, range_m=reach, kc=1.0, kl=0.0,
                               kq=float(lights.kq[0]), threads=numba.get_num_threads(),
                               bin_ms=float(np.median(bin_ms)), gather_ms=float(np.median(gather_ms)),
                               total_ms=float(np.median(np.add(bin_ms, gather_ms))),
                               lights_per_cell=float(bins.per_cell.mean())))
    return rows


def ambient_costs(report: Report, sizes: tuple[int, ...], points: int) -> list[dict]:
    rows = []
    for cells in sizes:
        city = make_city(seed=3, size=cells * 0.5)
        hm = rasterise_footprints(city, 0.5)
        hm = Heightmap(hm.heights[:cells, :cells], hm.x0, hm.z0, hm.cell)
        sky_view_factor(Heightmap(hm.heights[:8, :8], 0, 0, 0.5))  # compiled
        times = []
        for _ in range(3):
            start = time.perf_counter()
            values = sky_view_factor(hm)
            times.append((time.perf_counter() - start) * 1e3)
        rng = np.random.default_rng(cells)
        open_ground = np.flatnonzero(hm.heights.ravel() < 0.05)
        pick = rng.choice(open_ground, size=min(points, len(open_ground)), replace=False)
        xs, zs = hm.centres()
        at = np.stack([xs[pick % cells], zs[pick // cells]], axis=1)
        truth = sky_view_of_prisms(city.footprints, city.heights, at)
        error = np.abs(values.ravel()[pick] - truth)
        rows.append(report.add(table="ambient map", cells=f"{cells}x{cells}", directions=16,
                               threads=numba.get_num_threads(), build_ms=float(np.median(times)),
                               points=len(pick), mean_abs_error=float(error.mean()),
                               max_abs_error=float(error.max())))
    return rows


def approximation_error(report: Report, n: int, size: tuple[int, int], quick: bool) -> list[dict]:
    world = build_scene(SceneOptions(agents=n, width=size[0], height=size[1], keyframes=2 if quick else None,
                                     ambient_map=False, point_lights=True), progress=False)[0]
    world.insert(Sunlight(direction=NIGHT_SUN.direction, colour=NIGHT_SUN.colour, ambient=NIGHT_SUN.ambient))
    settings = world.resource(LightingSettings)
    set_camera(world, "street")
    camera = main_view(world).camera
    focus = (camera.target[0], camera.target[2])
    rows = []
    for count, radius, reach in ((10, 30.0, 16.0), (1000, 60.0, 8.0)):
        lamps(world, count, np.random.default_rng(count), focus, radius, reach, diffuse=6.0)
        settings.polygon_lamps_per_fragment = True
        reference, empty_ss = supersampled(world, {"activation": 1e9, "impostors": False},
                                           {"impostors": False, "polygons": False})
        settings.polygon_lamps_per_fragment = False
        empty, _ = still(world, impostors=False, polygons=False)
        max_tile = world.resource(LightingGPU).max_tile
        for label, render, per_pixel in (("engine frame (impostors), per-pixel key light", {}, True),
                                         ("engine frame (impostors), flat", {}, False),
                                         ("polygons, per-agent light, per-pixel key light",
                                          {"activation": 1e9, "impostors": False}, True)):
            settings.per_pixel = per_pixel
            image, _ = still(world, **render)
            mask = (np.abs(reference - empty_ss).sum(axis=2) > 1e-3) | (np.abs(image - empty).sum(axis=2) > 1e-3)
            rows.append(report.add(table="approximation error", lights_in_view=count, range_m=reach,
                                   variant=label, psnr_db=psnr(image, reference, mask),
                                   ssim=ssim(image, reference, mask), agent_pixels=int(mask.sum()),
                                   most_lights_in_a_tile=max_tile))
        settings.per_pixel = True
    world.close()
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = arguments("lighting: feature costs against the same frame without them, gather, ambient map, error")
    parser.add_argument("--counts", type=int, nargs="+", default=[10_000, 100_000])
    args = parser.parse_args(argv)
    size = (320, 240) if args.quick else (1024, 768)
    counts = [1000] if args.quick else args.counts
    report = Report("benchmarks.lighting")
    print(f"{size[0]} x {size[1]}, headless GL: {headless_context().info['GL_RENDERER']}, "
          f"numba threads: {numba.get_num_threads()}", flush=True)
    cost_rows, positions, bounds = [], None, None
    for n in counts:
        rows, positions, bounds = frame_costs(report, n, size, args.quick, 3 if args.quick else 7)
        cost_rows += rows
    gather_rows = gather_costs(report, positions, bounds, 1000 if args.quick else 10_000)
    ambient_rows = ambient_costs(report, (128, 256) if args.quick else (512, 1024, 2048), 20 if args.quick else 150)
    error_rows = approximation_error(report, counts[0], size, args.quick)
    print("\n1. frame cost of each feature (interleaved 7 rounds, 3 with --quick; median of 5 frames each; "
          "overhead: median and range over the rounds of the ratio to the baseline named, taken within each round; "
          "significant: the medians differ by more than the spreads)")
    report.print(cost_rows, ["agents", "view", "feature", "frame_ms", "spread_ms", "baseline", "overhead_frac",
                             "overhead_low_frac", "overhead_high_frac", "significant"])
    print("\n   the same frames by stage (median ms per frame, CPU side: a software rasteriser does part of the "
          "passes' work while they run and the rest at the frame's finish, which no stage holds; lighting = "
          "BinLights + LightGather + AmbientLookup)")
    report.print(cost_rows, ["agents", "view", "feature", *STAGES])
    print(f"\n2. gather, {gather_rows[0]['lights']} lights over the city of {gather_rows[0]['agents']} agents")
    report.print(gather_rows, ["lights", "agents", "range_m", "kc", "kl", "kq", "threads", "bin_ms", "gather_ms",
                               "total_ms",
                               "lights_per_cell"])
    print("\n3. ambient map: build time, and error against rays on the exact building prisms")
    report.print(ambient_rows, ["cells", "directions", "threads", "build_ms", "points", "mean_abs_error",
                                "max_abs_error"])
    print("\n4. image error against polygons lit per fragment by every light (4x4 samples per pixel), night, "
          "street view, agents' pixels")
    report.print(error_rows, ["lights_in_view", "range_m", "variant", "psnr_db", "ssim", "agent_pixels",
                              "most_lights_in_a_tile"])
    report.write(args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
