"""Whole frames: simulation, selection and drawing, impostors against polygons, speed beside error.

For each agent count (default city scaled to keep the density of 10,000
agents per 240 m square) frames along the orbit camera path are timed
(every system, then ``ctx.finish()`` so the GPU work is counted), with the
time per system; table 1 gives the median and spread. For the first count
the same crowd, from the same camera, is drawn still (dt = 0) with every
variant, the variants interleaved by the protocol (benchmarks/protocol.py):
polygons only (activation distance infinite, the full mesh: the speed
baseline), polygons only from the thesis' 4-level LOD chain (100/25/9/4% of
the triangles beyond 20/40/80 m: the second baseline), impostors only (the
defaults: nearest sample, antialiased, every azimuth group, one texture
level), alpha-tested (antialias off), with the azimuth groups thinned by
distance, with level 0 only and with 3 texture levels, hybrids (also at 4x and 8x the 12 m sampling distance, as the thesis
measured), no per-pixel depth, blended; table 2 gives each one's median
ms, speed-up over the polygon-only frame, and image error (PSNR and SSIM
over the pixels where either shows an agent) against the truth: the
polygon-only frame rendered at 4 x 4 samples per pixel and box-filtered
(``psnr_db``, ``ssim``), and against the polygon-only frame at one sample
per pixel (``psnr_1spp_db``, the old, weaker reference), from the orbit and
from a street view. Two bound rows (no timing) render the impostors
themselves at 4 x 4 samples per pixel: the error left once silhouettes are
anti-aliased.

    python -m benchmarks.frame [--counts 10000 100000] [--frames 20] [--json PATH] [--quick]
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.protocol import Report, arguments, interleaved  # noqa: E402
from engine.city.heightmap import Heightmap  # noqa: E402
from engine.city.model import City  # noqa: E402
from engine.gl import headless_context  # noqa: E402
from engine.image_metrics import psnr, ssim  # noqa: E402
from engine.impostor.lod import build_levels  # noqa: E402
from engine.render.crowd import DISTANCE_GROUPS, CrowdTemplate, RenderSettings  # noqa: E402
from engine.render.frame import RenderTarget, View, Views  # noqa: E402
from game.camera_paths import CameraGuide, place  # noqa: E402
from game.scene import SceneOptions, build_scene  # noqa: E402
from systems.rendering import main_view  # noqa: E402

FULL_MESH = (1e9, 1e9, 1e9)  # mesh distances that keep every polygon agent on the full mesh
VARIANTS = (("polygons only", {"activation": 1e9, "impostors": False}),
            ("polygons only, LOD chain 100/25/9/4%", {"activation": 1e9, "impostors": False,
                                                      "mesh_distances": (20.0, 40.0, 80.0)}),
            ("impostors only", {"activation": 0.0}),
            ("impostors, alpha-tested (no antialias)", {"activation": 0.0, "antialias": False}),
            ("impostors, azimuth groups by distance", {"activation": 0.0, "lod_distances": DISTANCE_GROUPS}),
            ("impostors, level 0 only", {"activation": 0.0, "texture_levels": 0}),
            ("impostors, 3 texture levels", {"activation": 0.0, "texture_levels": 3}),
            ("hybrid, polygons within 12 m", {"activation": 12.0}),
            ("hybrid, polygons within 30 m", {"activation": 30.0}),
            ("hybrid at 4x the sampling distance (48 m)", {"activation": 48.0}),
            ("hybrid at 8x the sampling distance (96 m)", {"activation": 96.0}),
            ("impostors, no per-pixel depth", {"activation": 0.0, "per_pixel_depth": False}),
            ("impostors, blended", {"activation": 0.0, "blend": True}),
            ("hybrid within 12 m, blended", {"activation": 12.0, "blend": True}))


def timed_frame(world) -> float:
    target = main_view(world).target
    start = time.perf_counter()
    world.step(1 / 30)
    target.ctx.finish()
    return (time.perf_counter() - start) * 1e3


def still(world, **settings) -> tuple[np.ndarray, float]:
    """Image of the current crowd state (dt = 0) with the given render settings, and its ms."""
    render = world.resource(RenderSettings)
    saved = {k: getattr(render, k) for k in settings}
    for k, v in settings.items():
        setattr(render, k, v)
    target = main_view(world).target
    start = time.perf_counter()
    world.step(0.0)
    target.ctx.finish()
    ms = (time.perf_counter() - start) * 1e3
    image = target.read().astype(np.float64) / 255
    for k, v in saved.items():
        setattr(render, k, v)
    return image, ms


def main(argv: list[str] | None = None) -> int:
    parser = arguments("frame time and image error")
    parser.add_argument("--counts", type=int, nargs="+", default=[10_000, 100_000])
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--width", type=int, default=1024)
    parser.add_argument("--height", type=int, default=768)
    args = parser.parse_args(argv)
    keyframes = None
    if args.quick:
        args.counts, args.frames, args.width, args.height, keyframes = [1000], 4, 320, 240, 2
    report = Report("benchmarks.frame")
    print(f"{args.width} x {args.height}, orbit camera, headless GL: {headless_context().info['GL_RENDERER']}")
    frames_rows, variant_rows = [], []
    for index, n in enumerate(args.counts):
        world, navigation, _ = build_scene(SceneOptions(agents=n, width=args.width, height=args.height,
                                                        keyframes=keyframes, polygon_lods=True), progress=False)
        world.resource(RenderSettings).mesh_distances = FULL_MESH  # the chain only where a variant asks for it
        bounds, guide = world.resource(City).bounds, CameraGuide(world.resource(Heightmap))
        view = main_view(world)
        for k in range(3):
            place(view.camera, "orbit", 0.1 + 0.001 * k, bounds, guide)
            timed_frame(world)
        per_system = {s.label(): 0.0 for s in world.active_systems}
        frames = []
        for k in range(args.frames):
            place(view.camera, "orbit", 0.1 + 0.2 * k / max(args.frames, 1), bounds, guide)
            frames.append(timed_frame(world))
            for name, ms in world.timings.items():
                per_system[name] += ms / args.frames
        systems_ms = sum(per_system.values())
        frames_rows.append(report.add(
            table="frames", agents=n, city=navigation.city.name, frame_ms=float(np.median(frames)),
            frame_min_ms=float(np.min(frames)), frame_max_ms=float(np.max(frames)), mean_frame_ms=float(np.mean(frames)),
            gpu_wait_ms=float(np.mean(frames) - systems_ms), impostors=view.draw.n_impostors,
            polygons=view.draw.n_polygons, culled=view.draw.culled,
            **{f"{k}_ms": round(v, 3) for k, v in per_system.items()}))
        if index == 0:
            levels = build_levels(world.resource(CrowdTemplate).db)
            db = world.resource(CrowdTemplate).db
            report.add(table="atlas", level0_mb=db.tight_bytes / 1e6,
                       all_levels_mb=(db.tight_bytes + sum(level.nbytes for level in levels)) / 1e6,
                       **{f"level{k}_mb": level.nbytes / 1e6 for k, level in enumerate(levels, start=1)})
            variant_rows += compare(world, report, "orbit", n)
            agent = world.agents["position"][world.agents.count // 2].astype(np.float64)
            view.camera.eye, view.camera.target = agent + [0.0, 6.0, 0.0], agent + [8.0, 0.0, 8.0]
            variant_rows += compare(world, report, "street, 6 m above an agent", n)
        world.close()
    print("\n1. frames along the orbit (median and spread over the frames; gpu_wait = frame - systems)")
    report.print(frames_rows, ["agents", "frame_ms", "frame_min_ms", "frame_max_ms", "gpu_wait_ms", "impostors",
                               "polygons", "culled"])
    print("\n   per system, ms:")
    report.print(frames_rows, ["agents"] + [k for k in frames_rows[0] if k.endswith("_ms") and k[0].isupper()])
    print("\n2. variants of one still frame, interleaved 3 rounds: median ms, speed-up over polygons only, error "
          f"against polygons at {SUPERSAMPLE}x{SUPERSAMPLE} samples per pixel (and at 1)")
    report.print(variant_rows, ["camera", "variant", "frame_ms", "spread_ms", "speedup", "speedup_vs_lod_chain",
                                "psnr_db", "ssim", "psnr_1spp_db"])
    report.write(args.json)
    return 0


SUPERSAMPLE = 4


BOUNDS = (("bound: impostors at 4x4 samples per pixel", {"activation": 0.0, "antialias": False}),
          ("bound: blended at 4x4 samples per pixel", {"activation": 0.0, "blend": True}))


def supersampled(world, *variants: dict, ss: int = SUPERSAMPLE) -> list[np.ndarray]:
    """Frames of the current state with each of ``variants``' settings at ss x ss samples per pixel, box-filtered."""
    views = world.resource(Views)
    main = views.main
    camera = dataclasses.replace(main.camera, width=main.target.width * ss, height=main.target.height * ss)
    big = views.add(View("supersampled", camera, RenderTarget(main.target.ctx, camera.width, camera.height)))
    images = []
    try:
        for settings in variants:
            still(world, **settings)
            image = big.target.read().astype(np.float64) / 255
            h, w = main.target.height, main.target.width
            images.append(image.reshape(h, ss, w, ss, 3).mean(axis=(1, 3)))
    finally:
        views.remove("supersampled")
        big.target.release()
    return images


def truth(world, ss: int = SUPERSAMPLE) -> tuple[np.ndarray, np.ndarray]:
    """Polygon-only frame of the current state at ss x ss samples per pixel, box-filtered; and the empty frame."""
    reference, empty = supersampled(world, {"activation": 1e9, "impostors": False},
                                    {"impostors": False, "polygons": False}, ss=ss)
    return reference, empty


def compare(world, report: Report, camera: str, n: int) -> list[dict]:
    """Every variant of the current frame, timed interleaved, with its error against the supersampled truth."""
    reference_ss, empty_ss = truth(world)
    empty, _ = still(world, impostors=False, polygons=False)
    images = {}

    def run(label, settings):
        def go():
            images[label], ms = still(world, **settings)
            return ms
        return go

    timings = interleaved({label: run(label, settings) for label, settings in VARIANTS}, rounds=3)
    one_spp = images["polygons only"]
    base, chain = timings["polygons only"].median, timings["polygons only, LOD chain 100/25/9/4%"].median
    rows = []
    for label, _ in VARIANTS:
        image = images[label]
        mask = (np.abs(reference_ss - empty_ss).sum(axis=2) > 1e-3) | (np.abs(image - empty).sum(axis=2) > 1e-3)
        mask_1spp = (np.abs(one_spp - empty).sum(axis=2) > 1e-3) | (np.abs(image - empty).sum(axis=2) > 1e-3)
        rows.append(report.add(table="variants", camera=camera, agents=n, variant=label,
                               frame_ms=timings[label].median, spread_ms=timings[label].spread,
                               speedup=base / timings[label].median,
                               speedup_vs_lod_chain=chain / timings[label].median,
                               psnr_db=psnr(image, reference_ss, mask),
                               ssim=ssim(image, reference_ss, mask),
                               psnr_1spp_db=psnr(image, one_spp, mask_1spp)))
    for (label, _), image in zip(BOUNDS, supersampled(world, *(settings for _, settings in BOUNDS))):
        mask = (np.abs(reference_ss - empty_ss).sum(axis=2) > 1e-3) | (np.abs(image - empty_ss).sum(axis=2) > 1e-3)
        rows.append(report.add(table="variants", camera=camera, agents=n, variant=label,
                               psnr_db=psnr(image, reference_ss, mask), ssim=ssim(image, reference_ss, mask)))
    return rows


if __name__ == "__main__":
    raise SystemExit(main())
