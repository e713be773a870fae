"""The city demo: a procedural city full of walking, impostor-rendered people.

With a display it opens a window (see game/window.py for the keys); with
``--headless``, or by itself when no window can be opened, it renders
``--frames`` frames along a camera path to PNG files in ``--out`` (an MP4
too when the ``video`` extra is installed) and writes ``metrics.json``
(per-frame ms, per-system ms, counts, crowd metrics).

    python game/city_demo.py                          # window, or headless if there is no display
    python game/city_demo.py --headless --frames 60 --out out/demo
    python game/city_demo.py --agents 100000 --config scene.toml --plugin mymodule:MyPlugin

A TOML config may set any option by its long name; the options are declared
once in game/options.py (``python -m game.options`` prints them).
"""

from __future__ import annotations

import sys
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from engine import EngineError  # noqa: E402
from engine.character.spec import CharacterOptions  # noqa: E402
from engine.timing import format_timings  # noqa: E402
from game.options import parse_args  # noqa: E402
from game.scene import SceneOptions, build_scene  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv, __doc__.splitlines()[0], __doc__)
    try:
        options = SceneOptions(agents=args.agents, seed=args.seed, width=args.width, height=args.height,
                               character=args.character, city=Path(args.city) if args.city else None,
                               character_options=CharacterOptions(up=args.character_up, yaw=args.character_yaw,
                                                                  height=args.character_height),
                               city_up=args.city_up, plugins=list(args.plugin), keyframes=args.keyframes,
                               mirror=args.mirror, polygon_lods=args.polygon_lods, activation=args.activation,
                               scene=args.scene, lamps=args.lamps, shadows=args.shadows, sun=args.sun,
                               sun_time=args.sun_time, latitude=args.latitude, date=args.date,
                               culling=args.culling, rerouting=args.rerouting)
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
