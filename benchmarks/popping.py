"""Popping: how much an agent's picture jumps as the camera orbits it, polygons against impostors.

The walker stands still (one keyframe, dt = 0) at the origin; the camera
circles it at the activation distance (12 m) and 10 degrees of elevation,
one degree per frame. Per frame: the mean absolute change of every pixel
between consecutive frames over the pixels where either frame shows the
agent (0..255), for polygons (the natural change of a turning view) and for
impostors (nearest sample, blended) baked on the displaced, origin (through
the template's centre) and PCA planes. A sample switch shows as a spike:
the report gives the mean change, the largest jump, and the largest jump
over the polygons' largest. ``--plot PATH`` draws the change over the
orbit (matplotlib, the ``plot`` extra).

    python -m benchmarks.popping [--degrees 360] [--plot out/popping.png] [--json PATH] [--quick]
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.protocol import Report, arguments  # noqa: E402
from engine import World  # noqa: E402
from engine.character.procedural import make_walker  # noqa: E402
from engine.impostor.baker import bake, bake_for_activation  # noqa: E402
from engine.impostor.layouts import LatLongLayout  # noqa: E402
from engine.render.crowd import RenderSettings  # noqa: E402
from engine.render.frame import SKY  # noqa: E402
from systems.rendering import RenderPlugin, main_view  # noqa: E402

SIZE = 384
DISTANCE = 12.0
ELEVATION = math.radians(10.0)


def orbit_images(model, db, degrees: int, **settings) -> list[np.ndarray]:
    world = World(seed=0, capacity=1)
    world.add_plugin(RenderPlugin(width=SIZE, height=SIZE, model=model, db=db, palettes=1,
                                  settings=RenderSettings(**settings), progress=False))
    world.spawn(1, position=[[0.0, 0.0, 0.0]], heading=0.0, anim_phase=0.0)
    camera, target = main_view(world).camera, main_view(world).target
    centre = np.array([0.0, float(db.centre[1]), 0.0])
    images = []
    for k in range(degrees + 1):
        a = math.radians(k)
        camera.eye = centre + DISTANCE * np.array([math.cos(ELEVATION) * math.sin(a), math.sin(ELEVATION),
                                                   math.cos(ELEVATION) * math.cos(a)])
        camera.target = centre
        world.step(0.0)
        images.append(target.read().astype(np.int16))
    world.close()
    return images


def changes(images: list[np.ndarray]) -> np.ndarray:
    sky = np.round(np.array(SKY) * 255).astype(np.int16)
    out = []
    for a, b in zip(images, images[1:]):
        mask = (np.abs(a - sky).sum(axis=2) > 6) | (np.abs(b - sky).sum(axis=2) > 6)
        out.append(float(np.abs(a - b)[mask].mean()) if mask.any() else 0.0)
    return np.array(out)


def main(argv: list[str] | None = None) -> int:
    parser = arguments("popping of impostors over an orbit, against polygons")
    parser.add_argument("--degrees", type=int, default=360)
    parser.add_argument("--plot", type=Path, help="write the change over the orbit as a PNG (needs matplotlib)")
    args = parser.parse_args(argv)
    if args.quick:
        args.degrees = 40
    report = Report("benchmarks.popping")
    model = make_walker()
    series = {"polygons": changes(orbit_images(model, bake(model, LatLongLayout(8, 3), bake_for_activation(
        DISTANCE, model.bounding_sphere()[1], keyframes=1), progress=False), args.degrees, activation=1e9))}
    for plane in ("displaced", "origin", "pca"):
        db = bake(model, LatLongLayout(), bake_for_activation(DISTANCE, model.bounding_sphere()[1], keyframes=1,
                                                              plane=plane), progress=False)
        for mode, blend in (("nearest", False), ("blended", True)):
            series[f"{plane}, {mode}"] = changes(orbit_images(model, db, args.degrees, activation=0.0, blend=blend))
    base = series["polygons"].max()
    for label, values in series.items():
        report.add(variant=label, mean_change=float(values.mean()), max_jump=float(values.max()),
                   jump_over_polygons=float(values.max() / base) if base > 0 else None)
    print(f"walker at {DISTANCE:.0f} m, {math.degrees(ELEVATION):.0f} deg up, 1 deg per frame over {args.degrees} deg, "
          f"{SIZE} x {SIZE}; change per frame, 0..255, over the agent's pixels")
    report.print()
    report.write(args.json)
    if args.plot:
        plot(series, args.plot)
    return 0


def plot(series: dict[str, np.ndarray], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4))
    for label, values in series.items():
        ax.plot(np.arange(1, len(values) + 1), values, label=label, lw=1.5 if label == "polygons" else 0.8)
    ax.set_xlabel("orbit angle, degrees")
    ax.set_ylabel("mean change per frame (0..255)")
    ax.set_title("Popping as the camera orbits an agent at the activation distance")
    ax.legend(fontsize=7, ncol=2)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
