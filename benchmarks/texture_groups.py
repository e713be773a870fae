"""Texture groups: every azimuth at every distance (the default), groups by distance, the thesis' by elevation.

For 10,000 agents in the default city, from a street view and a high
view, each rule selects samples for the same frame; the texture working
set is the atlas bytes of the distinct sample rectangles the drawn
impostors read, each at the texture level it is drawn from (albedo +
normal, RGBA8), beside the image error against
polygons at 4 x 4 samples per pixel (the frame benchmark's truth) and the
frame time of each rule (interleaved, 3 rounds).

    python -m benchmarks.texture_groups [--agents 10000] [--json PATH] [--quick]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.frame import still, truth  # noqa: E402
from benchmarks.protocol import Report, arguments, interleaved  # noqa: E402
from engine.image_metrics import psnr, ssim  # noqa: E402
from engine.impostor.lod import build_levels  # noqa: E402
from engine.render.crowd import DISTANCE_GROUPS, CrowdTemplate  # noqa: E402
from game.scene import SceneOptions, build_scene  # noqa: E402
from systems.rendering import main_view  # noqa: E402

RULES = {"all groups (default)": {"group_rule": "distance", "lod_distances": ()},
         "by distance, 120/60/30 m": {"group_rule": "distance", "lod_distances": DISTANCE_GROUPS},
         "by elevation (thesis)": {"group_rule": "elevation", "lod_distances": ()}}


def working_set_mb(world) -> float:
    """Atlas MB (albedo + normal, RGBA8) of the distinct (sample, texture level) rectangles the main view's
    impostors read: level 0's from the database (a mirrored record reads its partner's), the levels' from
    their own pages (engine/impostor/lod.py)."""
    draw, db = main_view(world).draw, world.resource(CrowdTemplate).db
    rows = draw.impostor_rows[: draw.n_impostors]
    records, levels = draw.choice[rows], draw.lod[rows]
    texels = 0.0
    for level in np.unique(levels):
        picked = np.unique(records[levels == level])
        if level == 0:
            sources = np.unique(db.source[picked])
            texels += float((db.rect[sources, 2].astype(np.int64) * db.rect[sources, 3]).sum())
            continue
        lod = build_levels(db)[int(level) - 1]
        shapes = np.array([page.shape[:2] for page in lod.albedo_pages], np.float64)[lod.page[picked]]
        uv = lod.uv[picked].astype(np.float64)
        texels += float((np.abs(uv[:, 2] - uv[:, 0]) * shapes[:, 1] * np.abs(uv[:, 3] - uv[:, 1]) * shapes[:, 0]).sum())
    return texels * 8 / 1e6


def main(argv: list[str] | None = None) -> int:
    parser = arguments("texture groups by distance and by elevation: working set and error")
    parser.add_argument("--agents", type=int, default=10_000)
    args = parser.parse_args(argv)
    size = (320, 240) if args.quick else (1024, 768)
    world, _, _ = build_scene(SceneOptions(agents=1_000 if args.quick else args.agents, width=size[0],
                                           height=size[1], keyframes=2 if args.quick else None), progress=False)
    report = Report("benchmarks.texture_groups")
    camera = main_view(world).camera
    agent = world.agents["position"][world.agents.count // 2].astype(np.float64)
    views = {"street, 6 m above an agent": (agent + [0.0, 6.0, 0.0], agent + [8.0, 0.0, 8.0]),
             "high, 150 m above the centre": (np.array([0.0, 150.0, -120.0]), np.zeros(3))}
    for label, (eye, target) in views.items():
        camera.eye, camera.target = eye, target
        reference, empty_ss = truth(world)
        empty, _ = still(world, impostors=False, polygons=False)
        images, sets = {}, {}

        def run(rule):
            def go():
                images[rule], ms = still(world, activation=0.0, **RULES[rule])
                sets[rule] = working_set_mb(world)
                return ms
            return go

        timings = interleaved({rule: run(rule) for rule in RULES}, rounds=3)
        for rule in RULES:
            mask = (np.abs(reference - empty_ss).sum(axis=2) > 1e-3) | (np.abs(images[rule] - empty).sum(axis=2) > 1e-3)
            report.add(camera=label, rule=rule, working_set_mb=sets[rule], frame_ms=timings[rule].median,
                       spread_ms=timings[rule].spread, psnr_db=psnr(images[rule], reference, mask),
                       ssim=ssim(images[rule], reference, mask))
    world.close()
    report.print()
    report.write(args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
