"""Whole frames at 1024 x 768: simulation, selection and drawing, impostors against polygons.

For each agent count (default city scaled to keep the density of 10,000
agents per 240 m square) the frame (every system, then ``ctx.finish()`` so
the GPU work is counted) is timed along the orbit camera, with the time
per system. For the first count the same crowd, from the same camera, is
also drawn with polygons only (activation distance infinite), from the
orbit and from a street view; the image error of the impostor frames (all
impostors, and the hybrid at several activation distances) against that
polygon-only frame is printed as PSNR and SSIM over the pixels where either
shows an agent.

    python -m benchmarks.frame [--counts 10000 100000] [--frames 20]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from engine.city.model import City  # noqa: E402
from engine.image_metrics import psnr, ssim  # noqa: E402
from engine.render.view import Camera  # noqa: E402
from game.camera_paths import place  # noqa: E402
from game.scene import SceneOptions, build_scene  # noqa: E402
from systems.crowd_draw import RenderTarget  # noqa: E402
from systems.impostor_select import DrawList, RenderSettings  # noqa: E402


def timed_frame(world) -> float:
    target = world.resource(RenderTarget)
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
    target = world.resource(RenderTarget)
    start = time.perf_counter()
    world.step(0.0)
    target.ctx.finish()
    ms = (time.perf_counter() - start) * 1e3
    image = target.read().astype(np.float64) / 255
    for k, v in saved.items():
        setattr(render, k, v)
    return image, ms


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="frame time and image error at 1024 x 768")
    parser.add_argument("--counts", type=int, nargs="+", default=[10_000, 100_000])
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--width", type=int, default=1024)
    parser.add_argument("--height", type=int, default=768)
    args = parser.parse_args(argv)
    print(f"{args.width} x {args.height}, orbit camera, headless GL: {end_renderer()}")
    for index, n in enumerate(args.counts):
        world, navigation, _ = build_scene(SceneOptions(agents=n, width=args.width, height=args.height),
                                           progress=False)
        size = max(world.resource(City).size)
        camera, draw = world.resource(Camera), world.resource(DrawList)
        for k in range(3):
            place(camera, "orbit", 0.1 + 0.001 * k, size)
            timed_frame(world)
        per_system = {s.label(): 0.0 for s in world.active_systems}
        frames = []
        for k in range(args.frames):
            place(camera, "orbit", 0.1 + 0.2 * k / max(args.frames, 1), size)
            frames.append(timed_frame(world))
            for name, ms in world.timings.items():
                per_system[name] += ms / args.frames
        print(f"\n{n} agents in {navigation.city.name}: {np.mean(frames):.1f} ms per frame "
              f"(median {np.median(frames):.1f}; {draw.n_impostors} impostors, {draw.n_polygons} polygons, "
              f"{draw.culled} culled in the last)")
        waiting = np.mean(frames) - sum(per_system.values())
        print("  where the time goes: " + ", ".join(f"{k} {v:.2f} ms" for k, v in per_system.items())
              + f", waiting for the GPU (llvmpipe) {waiting:.2f} ms")
        if index == 0:
            print("  orbit view:")
            compare(world)
            agent = world.agents["position"][world.agents.count // 2].astype(np.float64)
            camera.eye, camera.target = agent + [0.0, 6.0, 0.0], agent + [8.0, 0.0, 8.0]
            print("  street view, 6 m above an agent:")
            compare(world)
        world.close()
    return 0


def compare(world) -> None:
    """Impostor frames against the polygon-only frame of the same crowd and camera."""
    empty, _ = still(world, impostors=False, polygons=False)
    reference, poly_ms = still(world, activation=1e9, impostors=False)
    print(f"  polygon-only frame: {poly_ms:.0f} ms ({world.resource(DrawList).n_polygons} agents as "
          f"{world.resource(RenderTarget).crowd.db.info.get('triangles', 0)}-triangle meshes)")
    print(f"  {'variant':<34} {'ms':>8} {'speed-up':>9} {'PSNR dB':>8} {'SSIM':>7}")
    for label, settings in (("impostors only", {"activation": 0.0}),
                            ("hybrid, polygons within 12 m", {"activation": 12.0}),
                            ("hybrid, polygons within 30 m", {"activation": 30.0}),
                            ("impostors only, no per-pixel depth", {"activation": 0.0, "per_pixel_depth": False}),
                            ("impostors only, blended", {"activation": 0.0, "blend": True}),
                            ("hybrid within 12 m, blended", {"activation": 12.0, "blend": True})):
        image, ms = still(world, **settings)
        mask = (np.abs(reference - empty).sum(axis=2) > 1e-3) | (np.abs(image - empty).sum(axis=2) > 1e-3)
        print(f"  {label:<34} {ms:>8.1f} {poly_ms / ms:>8.0f}x {psnr(image, reference, mask):>8.2f} "
              f"{ssim(image, reference, mask):>7.4f}")


def end_renderer() -> str:
    from engine.gl import headless_context

    return headless_context().info["GL_RENDERER"]


if __name__ == "__main__":
    raise SystemExit(main())
