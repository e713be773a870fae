"""The city demo: a procedural city full of walking, impostor-rendered people.

With a display it opens a window (see game/window.py for the keys); with
``--headless``, or by itself when no window can be opened, it renders
``--frames`` frames along a camera path to PNG files in ``--out`` (an MP4
too when the ``video`` extra is installed) and writes ``metrics.json``
(per-frame ms, per-system ms, counts, crowd metrics).

    python game/city_demo.py                          # window, or headless if there is no display
    python game/city_demo.py --headless --frames 60 --out out/demo
    python game/city_demo.py --agents 100000 --config scene.toml --plugin mymodule:MyPlugin

A TOML config may set any option by its long name (agents, frames, seed,
character, city, plugin, width, height, path, activation, keyframes).
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from engine import EngineError  # noqa: E402
from engine.timing import format_timings  # noqa: E402
from game.camera_paths import PATHS  # noqa: E402
from game.scene import SceneOptions, build_scene  # noqa: E402

DEFAULTS = {"agents": 10_000, "frames": 120, "seed": 0, "character": "default", "city": None, "plugin": [],
            "width": 1024, "height": 768, "path": "orbit", "activation": 12.0, "keyframes": None,
            "out": "out/demo"}


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    parser.add_argument("--config", type=Path, help="TOML file with any of the options below")
    parser.add_argument("--agents", type=int, help="number of agents (default 10000)")
    parser.add_argument("--frames", type=int, help="headless: frames to render (default 120)")
    parser.add_argument("--seed", type=int, help="random seed (default 0)")
    parser.add_argument("--character", help="keyframe folder, .npz or default[:variant] (default: walker)")
    parser.add_argument("--city", help="city mesh, GeoJSON or .npz (default: procedural)")
    parser.add_argument("--plugin", action="append", metavar="module:Name", help="add a user plugin (repeatable)")
    parser.add_argument("--width", type=int, help="image width (default 1024)")
    parser.add_argument("--height", type=int, help="image height (default 768)")
    parser.add_argument("--path", choices=sorted(PATHS), help="headless camera path (default orbit)")
    parser.add_argument("--activation", type=float, help="polygon/impostor switch distance, m (default 12)")
    parser.add_argument("--keyframes", type=int, help="keyframes kept in the impostor bake (default all)")
    parser.add_argument("--out", help="headless output folder (default out/demo)")
    parser.add_argument("--headless", action="store_true", help="render offscreen to files, no window")
    args = parser.parse_args(argv)
    config = {}
    if args.config:
        try:
            config = tomllib.loads(args.config.read_text())
        except (OSError, tomllib.TOMLDecodeError) as exc:
            parser.error(f"cannot read config {args.config}: {exc}")
        unknown = sorted(set(config) - set(DEFAULTS))
        if unknown:
            parser.error(f"config {args.config} has unknown keys {unknown}; known: {sorted(DEFAULTS)}")
    for key, default in DEFAULTS.items():
        if getattr(args, key) is None:
            setattr(args, key, config.get(key, default))
    if isinstance(args.plugin, str):
        args.plugin = [args.plugin]
    if args.agents < 0 or args.frames < 0 or args.width < 1 or args.height < 1:
        parser.error("--agents and --frames must be >= 0, --width and --height >= 1")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    options = SceneOptions(agents=args.agents, seed=args.seed, width=args.width, height=args.height,
                           character=args.character, city=Path(args.city) if args.city else None,
                           plugins=list(args.plugin), keyframes=args.keyframes, activation=args.activation)
    try:
        if not args.headless:
            from game.window import display_available, run_window

            if display_available():
                return run_window(options)
            print("no display: running headless (use --headless to say so)", file=sys.stderr)
        from game.headless import run_headless

        world, navigation, _ = build_scene(options)
        summary = run_headless(world, args.frames, Path(args.out), args.path)
        print(f"{navigation.city.name}: {world.agents.count} agents, {args.frames} frames "
              f"{args.width}x{args.height}, mean {summary['mean_frame_ms']:.1f} ms per frame -> {args.out}")
        print(format_timings(world))
        world.close()
    except EngineError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
