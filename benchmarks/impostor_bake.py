"""Impostor database: bake speed, memory, and image error against the view budget.

Prints three tables, all measured in this run on this machine:

1. bake time of the default walker at 32 x 8 views x 16 keyframes, 128 px
   (the thesis' setting), with pages, tight and regular-grid memory, and
   the same with mirroring;
2. image error against views per keyframe for both layouts at several
   budgets: the impostor the layout picks, seen from random off-sample
   directions at the sampling distance, against the polygon render (PSNR and
   SSIM over the character's pixels), beside each layout's stated worst-case
   angular error;
3. the three impostor planes (displaced, origin, PCA) at 256 views.

    python -m benchmarks.impostor_bake [--quick] [--json PATH]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.protocol import Report, arguments  # noqa: E402
from engine.character.procedural import make_walker  # noqa: E402
from engine.impostor.accuracy import AccuracyRenderer, ViewCamera  # noqa: E402
from engine.impostor.baker import REFERENCE_HEIGHT_PX, BakeParams, bake, bake_for_activation  # noqa: E402
from engine.impostor.layouts import LatLongLayout, OctahedralLayout  # noqa: E402

BUDGETS = {64: (LatLongLayout(16, 4), OctahedralLayout(8)),
           144: (LatLongLayout(24, 6), OctahedralLayout(12)),
           256: (LatLongLayout(32, 8), OctahedralLayout(16))}


def random_views(n: int, seed: int) -> np.ndarray:
    """Directions (n, 3) uniform on the upper hemisphere."""
    d = np.random.default_rng(seed).normal(size=(n, 3))
    d[:, 1] = np.abs(d[:, 1])
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def image_error(model, db, views: np.ndarray, magnification: float = 1.0) -> tuple[float, float, float]:
    """Mean PSNR, mean SSIM and worst PSNR over ``views`` and every kept keyframe.

    ``magnification``: screen pixels per bake texel (the accuracy camera's
    image is that many times the bake's size, from the bake distance).
    """
    acc = AccuracyRenderer(model, db)
    size = max(8, int(round(int(db.params["image_size"]) * magnification)))
    try:
        scores = [acc.compare(k, ViewCamera.like_bake(db, d, size=size)) for k in range(db.keyframes) for d in views]
    finally:
        acc.release()
    p = np.array([s[0] for s in scores])
    return float(p.mean()), float(np.mean([s[1] for s in scores])), float(p.min())


def main(argv: list[str] | None = None) -> int:
    parser = arguments("impostor bake speed, memory and error (--quick: 4 keyframes in table 1, fewer views)")
    parser.add_argument("--views", type=int, default=60, help="random off-sample views per keyframe (default 60)")
    args = parser.parse_args(argv)
    report = Report("benchmarks.impostor_bake")
    model = make_walker()
    frames = 4 if args.quick else None

    print(f"1. bake of {model.name} ({model.triangles} triangles, {model.keyframes} keyframes), 32 x 8 views, 128 px")
    print(f"{'mirror':>7} {'samples':>8} {'stored':>7} {'pages':>6} {'seconds':>8} {'views/s':>8} "
          f"{'tight MB':>9} {'grid MB':>8} {'tight/grid':>10}")
    for mirror in (False, True):
        start = time.perf_counter()
        db = bake(model, LatLongLayout(), BakeParams(mirror=mirror, keyframes=frames), progress=False)
        seconds = time.perf_counter() - start
        report.add(table="bake", mirror=mirror, samples=db.count, stored=db.info["stored"],
                   pages=len(db.albedo_pages), bake_s=seconds, tight_mb=db.tight_bytes / 1e6,
                   grid_mb=db.grid_bytes / 1e6, tight_over_grid=db.tight_bytes / db.grid_bytes)
        print(f"{str(mirror):>7} {db.count:>8} {db.info['stored']:>7} {len(db.albedo_pages):>6} {seconds:>8.1f} "
              f"{db.info['stored'] / seconds:>8.0f} {db.tight_bytes / 1e6:>9.1f} {db.grid_bytes / 1e6:>8.1f} "
              f"{db.tight_bytes / db.grid_bytes:>10.1%}")

    views = random_views(args.views // (3 if args.quick else 1), seed=7)
    print(f"\n2. image error against the view budget ({len(views)} random views x 2 keyframes, 128 px, 20 m)")
    print(f"{'views':>6} {'layout':<42} {'worst angle deg':>15} {'mean PSNR dB':>13} {'worst PSNR':>11} "
          f"{'mean SSIM':>10} {'bake s':>7}")
    for budget, layouts in BUDGETS.items():
        for layout in layouts:
            start = time.perf_counter()
            db = bake(model, layout, BakeParams(keyframes=2), progress=False)
            seconds = time.perf_counter() - start
            mean_psnr, mean_ssim, worst = image_error(model, db, views)
            report.add(table="budget", views=budget, layout=repr(layout),
                       worst_angle_deg=float(np.degrees(layout.max_error())), psnr_db=mean_psnr,
                       worst_psnr_db=worst, ssim=mean_ssim, bake_s=seconds)
            print(f"{budget:>6} {repr(layout):<42} {np.degrees(layout.max_error()):>15.2f} {mean_psnr:>13.2f} "
                  f"{worst:>11.2f} {mean_ssim:>10.4f} {seconds:>7.1f}")

    print("\n3. impostor plane (32 x 8 views, 2 keyframes, same random views)")
    print(f"{'plane':<10} {'mean PSNR dB':>13} {'worst PSNR':>11} {'mean SSIM':>10}")
    for plane in ("displaced", "origin", "pca"):
        db = bake(model, LatLongLayout(), BakeParams(keyframes=2, plane=plane), progress=False)
        mean_psnr, mean_ssim, worst = image_error(model, db, views)
        report.add(table="plane", plane=plane, psnr_db=mean_psnr, worst_psnr_db=worst, ssim=mean_ssim)
        print(f"{plane:<10} {mean_psnr:>13.2f} {worst:>11.2f} {mean_ssim:>10.4f}")

    radius = model.bounding_sphere()[1]
    params = bake_for_activation(12.0, radius, keyframes=2)
    print(f"\n4. magnification: the default bake for a 12 m activation distance on the {REFERENCE_HEIGHT_PX}-pixel "
          f"reference screen ({params.image_size} px at {params.distance:.0f} m), seen at 0.5, 1 and 1.67 screen "
          f"pixels per texel (1.67: images baked for 20 m shown from 12 m)")
    db = bake(model, LatLongLayout(), params, progress=False)
    print(f"{'magnification':>13} {'mean PSNR dB':>13} {'worst PSNR':>11} {'mean SSIM':>10}")
    for magnification in (0.5, 1.0, 1.67):
        mean_psnr, mean_ssim, worst = image_error(model, db, views, magnification)
        report.add(table="magnification", magnification=magnification, image_size=params.image_size,
                   psnr_db=mean_psnr, worst_psnr_db=worst, ssim=mean_ssim)
        print(f"{magnification:>13.2f} {mean_psnr:>13.2f} {worst:>11.2f} {mean_ssim:>10.4f}")
    report.write(args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
