"""Headless runs of the demo: frames along a camera path to PNG (and MP4), and a metrics JSON."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from PIL import Image
from tqdm import tqdm

from engine.atomic import atomic_write
from engine.jsonio import dumps
from engine.city.heightmap import Heightmap
from engine.city.model import City
from engine.render.lights import PointLights
from engine.render.shadow_gpu import ShadowSettings
from engine.world import World
from game.camera_paths import CameraGuide, place
from systems.culling import CullingSettings
from systems.lighting import LIGHTING_SYSTEMS
from systems.shadow_coverage import classes
from systems.shadows import SHADOW_SYSTEMS
from systems.navigation_metrics import CrowdMetrics
from systems.rendering import main_view


def run_headless(world: World, frames: int, out: Path, path: str = "orbit", dt: float = 1 / 30,
                 video: bool = True, progress: bool = True) -> dict:
    """Render ``frames`` frames to ``out``/frame_NNNN.png; write ``out``/metrics.json; return the metrics.

    If a step fails, the frames written so far stay, ``metrics.json`` is
    still written (with ``"error"``: the message and ``"frames_done"``), and
    the error is raised again.
    """
    out.mkdir(parents=True, exist_ok=True)
    view = main_view(world)
    camera, target, draw = view.camera, view.target, view.draw
    bounds, guide = world.resource(City).bounds, CameraGuide(world.resource(Heightmap))
    crowd = CrowdMetrics(world)
    crowd.mark()  # the start of the stuck and progress window: the whole run
    writer = open_video(out / "frames.mp4") if video and frames else None
    records, error = [], None
    try:
        for k in tqdm(range(frames), desc="frames", unit="frame", disable=not progress, leave=False):
            place(camera, path, k / max(frames, 1), bounds, guide)
            start = time.perf_counter()
            world.step(dt)
            image = target.read()
            frame_ms = (time.perf_counter() - start) * 1e3
            Image.fromarray(image).save(out / f"frame_{k:04d}.png")
            if writer is not None:
                writer.append_data(image)
            lighting_ms = sum(world.timings.get(name, 0.0) for name in LIGHTING_SYSTEMS)
            records.append({"frame": k, "frame_ms": frame_ms, "systems_ms": dict(world.timings),
                            "lighting_ms": lighting_ms, **shadow_metrics(world),
                            "impostors": draw.n_impostors, "polygons": draw.n_polygons, "culled": draw.culled,
                            **culling_metrics(draw)})
    except Exception as exc:
        error = exc
    finally:
        if writer is not None:
            writer.close()
    summary = {
        "agents": world.agents.count,
        "frames": frames,
        "width": target.width,
        "height": target.height,
        "path": path,
        "mean_frame_ms": float(np.mean([r["frame_ms"] for r in records])) if records else 0.0,
        "lights": world.resource(PointLights).count if world.has(PointLights) else 0,
        "lighting_ms": float(np.mean([r["lighting_ms"] for r in records])) if records else 0.0,
        "shadows": world.resource(ShadowSettings).mode if world.has(ShadowSettings) else "none",
        "shadows_ms": float(np.mean([r["shadows_ms"] for r in records])) if records else 0.0,
        "culling": world.resource(CullingSettings).method if world.has(CullingSettings) else "none",
        **{f"mean_{k}": float(np.mean([r[k] for r in records])) if records else 0.0
           for k in ("frustum_culled", "occluded", "drawn", "culling_ms")},
        "video": str(out / "frames.mp4") if writer is not None else None,
        "crowd": crowd(),
        "per_frame": records,
        "frames_done": len(records),
        "error": None if error is None else f"{type(error).__name__}: {error}",
    }
    with atomic_write(out / "metrics.json") as handle:
        handle.write(dumps(summary).encode())
    if error is not None:
        raise error
    return summary


def open_video(path: Path):
    """An MP4 writer when the optional ``video`` extra (imageio-ffmpeg) is installed, else None."""
    try:
        import imageio.v2 as imageio

        return imageio.get_writer(path, fps=30, codec="libx264", quality=7)
    except Exception:  # no imageio, or no ffmpeg backend: the PNG frames are still written
        return None


def culling_metrics(draw) -> dict:
    """This frame's culling counts of the main view and the culler's ms."""
    return {"frustum_culled": draw.frustum_culled, "occluded": draw.occluded,
            "drawn": draw.n_impostors + draw.n_polygons, "culling_ms": draw.culling_ms}


def shadow_metrics(world) -> dict:
    """This frame's shadow figures: the shadow systems' ms and, with the height map, agents per coverage class."""
    out = {"shadows_ms": sum(world.timings.get(name, 0.0) for name in (*SHADOW_SYSTEMS, "ShadowCasterPass",
                                                                      "FakeShadowPass"))}
    if "shadow" in world.agents:
        counts = np.bincount(classes(world.agents["shadow"][:, 0]), minlength=3)
        out.update(uncovered=int(counts[0]), partly_covered=int(counts[1]), fully_covered=int(counts[2]))
    return out
