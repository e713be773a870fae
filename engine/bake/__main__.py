"""Bake an impostor database.

    python -m engine.bake default --out walker.impostors.npz
    python -m engine.bake my_keyframes/ --out hero.npz --up z --yaw -90 --height 1.8 --layout octahedral --octa 16
    python -m engine.bake "hero/:up=z,yaw=-90,scale=0.01" --out hero.npz

INPUT is a folder of keyframe meshes, a character ``.npz``, or ``default``
(the procedural walker; ``default:tall`` etc. for its variants). Options
may follow the path (``PATH:up=z,yaw=-90``), come from the flags below, or
from ``character.toml`` in the folder (``NAME.toml`` beside an .npz), in
that order of precedence. The database written holds the source model too,
so ``python game/city_demo.py --character hero.npz`` runs a crowd from it.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from engine.character.procedural import VARIANTS
from engine.character.spec import CharacterOptions
from engine.character.template import load_template
from engine.errors import EngineError, InvalidValueError
from engine.impostor.baker import BakeParams, bake
from engine.impostor.layouts import LatLongLayout, OctahedralLayout
from engine.impostor.plane import PLANES


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m engine.bake", description=__doc__.splitlines()[1],
                                     formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    parser.add_argument("input", help=f"keyframe folder, .npz, or default[:{'|'.join(VARIANTS)}]")
    parser.add_argument("--out", required=True, type=Path, help="database file to write")
    parser.add_argument("--layout", choices=("latlong", "octahedral"), default="latlong")
    parser.add_argument("--azimuths", type=int, default=32, help="lat-long azimuths (default 32)")
    parser.add_argument("--elevations", type=int, default=8, help="lat-long elevation rings (default 8)")
    parser.add_argument("--octa", type=int, default=16, help="octahedral grid size n (n x n views, default 16)")
    parser.add_argument("--size", type=int, default=128, help="sample image size in pixels (default 128)")
    parser.add_argument("--distance", type=float, default=20.0, help="sampling distance in metres (default 20)")
    parser.add_argument("--keyframes", type=int, default=None, help="keep this many evenly spaced keyframes")
    parser.add_argument("--plane", choices=PLANES, default="displaced", help="impostor plane (default displaced)")
    parser.add_argument("--mirror", action="store_true", help="store one of each mirror pair of samples")
    parser.add_argument("--page-size", type=int, default=4096, help="maximum atlas page edge (default 4096)")
    parser.add_argument("--up", choices=("x", "y", "z"), help="up axis of loaded meshes (default y)")
    parser.add_argument("--yaw", type=float, help="turn loaded meshes about up by this many degrees to face +Z")
    parser.add_argument("--height", type=float, help="height of the tallest keyframe, m (default 1.75)")
    parser.add_argument("--scale", type=float, help="multiply loaded meshes by this instead (0.01 for cm)")
    parser.add_argument("--cycle-length", type=float, help="metres walked per animation cycle")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    started = time.perf_counter()
    try:
        given = CharacterOptions(up=args.up, yaw=args.yaw, height=args.height, scale=args.scale,
                                 cycle_length=args.cycle_length)
        model, baked = load_template(args.input, given)
        if baked is not None:
            raise InvalidValueError(f"{args.input!r} is already a baked database; give its source model")
        if args.layout == "latlong":
            layout = LatLongLayout(args.azimuths, args.elevations)
        else:
            layout = OctahedralLayout(args.octa)
        params = BakeParams(image_size=args.size, distance=args.distance, plane=args.plane, mirror=args.mirror,
                            page_size=args.page_size, keyframes=args.keyframes)
        db = bake(model, layout, params, progress=not args.quiet)
        db.save(args.out)
    except (EngineError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    seconds = time.perf_counter() - started
    mb = args.out.stat().st_size / 1e6
    print(f"{model.name}: {model.triangles} triangles, {db.keyframes} keyframes x {layout.count} views "
          f"({layout.kind}, worst view error {math.degrees(layout.max_error()):.2f} deg)")
    print(f"samples {db.count} (stored {db.info['stored']}), pages {len(db.albedo_pages)}, "
          f"tight {db.tight_bytes / 1e6:.1f} MB vs grid {db.grid_bytes / 1e6:.1f} MB "
          f"({100 * db.tight_bytes / db.grid_bytes:.0f}%), file {mb:.1f} MB, {seconds:.1f} s -> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
