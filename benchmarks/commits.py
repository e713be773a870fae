"""Frame time of two commits on this machine, interleaved: did a change slow the frame down?

Each commit is checked out into a temporary git worktree; this script then
runs the same timing in each, alternately (A, B, A, B, ...: at least 3
rounds), each in its own process: the demo scene for the agent count, 3
warm-up frames, then 20 frames along the orbit path, every frame timed to
``ctx.finish()``. It prints each commit's median of the per-run medians and
their spread, and says "same" when the difference is inside the spread;
then each system's median ms in both (where the old commit records them),
the whole step, the systems summed and the wait for the GPU after the
step, to trace a difference to a stage.
The timing code copes with the scene API before and after the render stage
was opened up (commit 7fe2ef0).

``--scene`` sets scene options in both (those a commit lacks are ignored
there, and listed in the JSON): with the features added since the old
commit switched off, the comparison is like with like.

    python -m benchmarks.commits 75f7c77 HEAD [--agents 10000 100000] [--rounds 3] [--scene KEY=VALUE ...]
                                 [--json PATH]
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.protocol import Report, Timing, arguments, ratio_text  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent

DRIVER = r'''
import json, sys, time
import numpy as np
sys.path.insert(0, ".")
from engine.city.model import City
from game.scene import SceneOptions, build_scene
import game.camera_paths as paths
import dataclasses
n, frames, asked = int(sys.argv[1]), int(sys.argv[2]), json.loads(sys.argv[3])
fields = {f.name for f in dataclasses.fields(SceneOptions)}
world, _, _ = build_scene(SceneOptions(agents=n, **{k: v for k, v in asked.items() if k in fields}), progress=False)
try:
    from engine.city.heightmap import Heightmap
    from systems.rendering import main_view
    view = main_view(world)
    camera, target = view.camera, view.target
    guide = paths.CameraGuide(world.resource(Heightmap))
    place = lambda t: paths.place(camera, "orbit", t, world.resource(City).bounds, guide)
except ImportError:  # before the render stage was opened up
    from engine.render.view import Camera
    from systems.crowd_draw import RenderTarget
    camera, target = world.resource(Camera), world.resource(RenderTarget)
    place = lambda t: paths.place(camera, "orbit", t, max(world.resource(City).size))
waits = []
def timed():
    start = time.perf_counter(); world.step(1 / 30); stepped = time.perf_counter(); target.ctx.finish()
    end = time.perf_counter()
    waits.append(((stepped - start) * 1e3, (end - stepped) * 1e3))
    return (end - start) * 1e3
for k in range(3):
    place(0.1 + 0.001 * k); timed()
ms, systems = [], {}
waits.clear()
for k in range(frames):
    place(0.1 + 0.2 * k / frames); ms.append(timed())
    for name, value in getattr(world, "timings", {}).items():
        systems.setdefault(name, []).append(value)
steps, finishes = zip(*waits)
summed = [float(sum(v[k] for v in systems.values() if len(v) == len(ms))) for k in range(len(ms))]
systems["(step, all of it)"] = list(steps)
systems["(systems, summed)"] = summed
systems["(GPU finish after the step)"] = list(finishes)
print(json.dumps({"median_ms": float(np.median(ms)), "ignored": sorted(set(asked) - fields),
                  "systems_ms": {name: float(np.median(v)) for name, v in systems.items()}}))
'''


def run(tree: Path, agents: int, frames: int, scene: dict) -> dict:
    """One timing run in ``tree``: {"median_ms": frame, "systems_ms": {system: median ms}, "ignored": [the
    ``scene`` options that commit's SceneOptions does not have]}."""
    out = subprocess.run([sys.executable, "-c", DRIVER, str(agents), str(frames), json.dumps(scene)], cwd=tree,
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def scene_options(pairs: list[str]) -> dict:
    """``KEY=VALUE`` pairs as a dict, each value JSON (a bare word is a string)."""
    options = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key.isidentifier():
            raise SystemExit(f"--scene takes KEY=VALUE pairs, got {pair!r}")
        try:
            options[key] = json.loads(value)
        except json.JSONDecodeError:
            options[key] = value
    return options


def main(argv: list[str] | None = None) -> int:
    parser = arguments("frame time of two commits, interleaved")
    parser.add_argument("old")
    parser.add_argument("new")
    parser.add_argument("--agents", type=int, nargs="+", default=[10_000, 100_000])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--scene", nargs="+", default=[], metavar="KEY=VALUE",
                        help="scene options for both commits (JSON values: shadows=\"none\" ambient_map=false); "
                             "a commit whose SceneOptions lacks one ignores it, and the report says so")
    args = parser.parse_args(argv)
    scene = scene_options(args.scene)
    if args.quick:
        args.agents, args.frames = [1000], 5
    report = Report("benchmarks.commits")
    with tempfile.TemporaryDirectory() as scratch:
        trees = {}
        for label, rev in (("old", args.old), ("new", args.new)):
            trees[label] = Path(scratch) / label
            subprocess.run(["git", "worktree", "add", "--detach", "-q", str(trees[label]), rev], cwd=ROOT, check=True)
        try:
            for n in args.agents:
                samples, ignored = {"old": [], "new": []}, {"old": [], "new": []}
                systems = {"old": {}, "new": {}}
                for _ in range(max(args.rounds, 3)):
                    for label in ("old", "new"):
                        result = run(trees[label], n, args.frames, scene)
                        samples[label].append(result["median_ms"])
                        ignored[label] = result.get("ignored", [])
                        for name, ms in result.get("systems_ms", {}).items():
                            systems[label].setdefault(name, []).append(ms)
                old, new = Timing(tuple(samples["old"])), Timing(tuple(samples["new"]))
                report.add(table="frames", agents=n, old=args.old, new=args.new, old_frame_ms=old.median,
                           old_low_ms=old.low, old_high_ms=old.high, new_frame_ms=new.median, new_low_ms=new.low,
                           new_high_ms=new.high, new_over_old=ratio_text(new, old), scene=scene,
                           old_ignored=ignored["old"], new_ignored=ignored["new"])
                for name in dict.fromkeys([*systems["old"], *systems["new"]]):
                    a, b = (float(np.median(systems[label][name])) if name in systems[label] else None
                            for label in ("old", "new"))
                    report.add(table="systems", agents=n, system=name, old_ms=a, new_ms=b,
                               new_minus_old_ms=None if a is None or b is None else b - a)
        finally:
            for tree in trees.values():
                subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT, check=False)
    print("frames (median of the per-run medians, and their range):")
    report.print([r for r in report.rows if r["table"] == "frames"],
                 ["agents", "old", "new", "old_frame_ms", "old_low_ms", "old_high_ms", "new_frame_ms", "new_low_ms",
                  "new_high_ms", "new_over_old"])
    print("\nper system (median over the runs of each run's median ms; CPU side: a software rasteriser does part of "
          "the passes' work while they run and the rest at the finish):")
    report.print([r for r in report.rows if r["table"] == "systems"],
                 ["agents", "system", "old_ms", "new_ms", "new_minus_old_ms"])
    report.write(args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
