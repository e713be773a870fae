"""The demo's options, each declared once: the command-line flags, the TOML config check and the README list.

``OPTIONS`` is the table. :func:`parse_args` turns it into argparse flags,
reads ``--config`` (a TOML file that may set any option but ``config``
by its long name, with underscores or dashes), checks every config value's type against
the table, and fills what is left with the defaults. :func:`markdown`
writes the README's option list (``python -m game.options`` prints it; a
test keeps the README in step with it).
"""

from __future__ import annotations

import argparse
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from engine.character.procedural import CROWD, VARIANTS
from engine.errors import InvalidValueError
from game.camera_paths import PATH_NAMES
from systems.culling.system import METHODS as CULLING_METHODS


@dataclass(frozen=True)
class Option:
    """One option: ``name`` (long flag, TOML key), ``kind`` (int, float, str, bool, list), default, help."""

    name: str
    kind: type
    default: object
    help: str
    choices: tuple[str, ...] = ()
    minimum: float | None = None
    config: bool = True  # may be set from a TOML config

    @property
    def shown_default(self) -> str | None:
        """The default as the help and the README show it (None: nothing worth showing)."""
        if self.default is None or self.default is False or self.default == []:
            return None
        return ", ".join(self.default) if isinstance(self.default, list) else str(self.default)

    @property
    def flag(self) -> str:
        return "--" + self.name.replace("_", "-")

    def check(self, value: object, where: str) -> object:
        """``value`` if it fits this option, else InvalidValueError naming the option and ``where``."""
        if self.kind is list:
            items = [value] if isinstance(value, str) else value
            if not isinstance(items, list) or not all(isinstance(v, str) for v in items):
                raise InvalidValueError(f"{where}: {self.name} must be a string or a list of strings, got {value!r}")
            return list(items)
        ok = isinstance(value, self.kind) and not (self.kind is not bool and isinstance(value, bool))
        if self.kind is float and isinstance(value, int) and not isinstance(value, bool):
            value, ok = float(value), True
        if value is None and self.default is None:
            return None
        if not ok:
            raise InvalidValueError(f"{where}: {self.name} must be {self.kind.__name__}, got {value!r}")
        if self.kind is float and not math.isfinite(value):
            raise InvalidValueError(f"{where}: {self.name} must be finite, got {value!r}")
        if self.choices and value not in self.choices:
            raise InvalidValueError(f"{where}: {self.name} must be one of {list(self.choices)}, got {value!r}")
        if self.minimum is not None and value < self.minimum:
            raise InvalidValueError(f"{where}: {self.name} must be >= {self.minimum}, got {value!r}")
        return value


OPTIONS: tuple[Option, ...] = (
    Option("config", str, None, "TOML file setting any of these options by name", config=False),
    Option("headless", bool, False, "render offscreen to files, no window"),
    Option("agents", int, 10_000, "number of agents", minimum=0),
    Option("frames", int, 120, "headless: frames to render", minimum=0),
    Option("seed", int, 0, "random seed", minimum=0),
    Option("character", list, ["crowd"], "keyframe folder, character .npz, baked database, default[:VARIANT] "
           f"({', '.join(v for v in VARIANTS if v != 'default')}) or crowd ({len(CROWD)} bodies mixed); options after a colon: "
           "PATH:up=z,yaw=-90,height=1.75,weight=0.3 (repeatable: several templates in one crowd, in proportion to "
           "their weights)"),
    Option("character_up", str, None, "up axis of loaded characters (default y, or their character.toml)",
           choices=("x", "y", "z")),
    Option("character_yaw", float, None, "turn loaded characters about up by this many degrees to face +Z"),
    Option("character_height", float, None, "height of the tallest keyframe of loaded characters, m (default 1.75)",
           minimum=0.01),
    Option("city", str, None, "city mesh, GeoJSON or .npz (default: procedural)"),
    Option("city_up", str, "y", "up axis of a mesh city", choices=("x", "y", "z")),
    Option("plugin", list, [], "add a user plugin, module:Name (repeatable)"),
    Option("width", int, 1024, "image width, pixels", minimum=1),
    Option("height", int, 768, "image height, pixels", minimum=1),
    Option("path", str, "orbit", "headless camera path (street: a walk along the streets at eye height)",
           choices=PATH_NAMES),
    Option("activation", float, 12.0, "polygon/impostor switch distance, m", minimum=0.0),
    Option("keyframes", int, None, "keyframes kept in the impostor bake (default all)", minimum=1),
    Option("polygon_lods", bool, False, "near agents from a 4-level polygon LOD chain (100/25/9/4% of the "
           "triangles, beyond 20/40/80 m; needs the lod extra)"),
    Option("mirror", bool, False, "bake one of each mirror pair of samples (half the atlas; needs a template "
           "that is its own mirror image half a cycle later, as the walker is)"),
    Option("scene", str, "day", "day (sun and ambient map) or night (sun below the horizon, street lamps, lanterns)",
           choices=("day", "night")),
    Option("lamps", int, 1200, "night: street lamps (at most as many as the kerbs take at 9 m spacing)", minimum=0),
    Option("shadows", str, "thesis", "none; thesis (shadow height map on the crowd and the ground, fake ground "
           "shadows); shadowmap (sun shadow maps for everything); hybrid (height map for the buildings, shadow maps "
           "for the crowd's shadows on the city and on itself)", choices=("none", "thesis", "shadowmap", "hybrid")),
    Option("sun", str, None, "day: the sun's compass azimuth and elevation, degrees, AZ,EL (e.g. 250,12)"),
    Option("sun_time", str, None, "day: the sun at this local solar time, HH:MM (with --latitude and --date)"),
    Option("latitude", float, 48.85, "latitude for --sun-time, degrees"),
    Option("date", str, "06-21", "date for --sun-time, MM-DD"),
    Option("culling", str, "2.5d", "occlusion culling of the crowd: none (frustum only); 2.5d (the thesis' kd-tree "
           "and occlusion horizon); hiz (the buildings' depth pyramid)", choices=CULLING_METHODS),
    Option("rerouting", str, "spread", "the crowd's rerouting round congestion: spread (each batch of flow fields "
           "over the steps until the next, for an even frame rate) or at_once (one step pays a batch: the "
           "benchmarks' and the library's default)", choices=("spread", "at_once")),
    Option("out", str, "out/demo", "headless output folder"),
)


def _parser(description: str, epilog: str) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=description, epilog=epilog,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    for o in OPTIONS:
        text = o.help + ("" if o.shown_default is None else f" (default {o.shown_default})")
        text = text.replace("%", "%%")  # argparse formats help with %: a literal one would break --help
        if o.kind is bool:
            parser.add_argument(o.flag, dest=o.name, action="store_true", default=None, help=text)
        elif o.kind is list:
            parser.add_argument(o.flag, dest=o.name, action="append", metavar="VALUE", help=text)
        else:
            parser.add_argument(o.flag, dest=o.name, type=o.kind, choices=o.choices or None, help=text)
    return parser


def read_config(path: Path) -> dict:
    """The checked options of a TOML file (keys with dashes or underscores)."""
    try:
        raw = tomllib.loads(Path(path).read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InvalidValueError(f"cannot read config {path}: {exc}") from None
    known = {o.name: o for o in OPTIONS if o.config}
    config = {}
    for key, value in raw.items():
        name = key.replace("-", "_")
        if name not in known:
            raise InvalidValueError(f"config {path} has an unknown key {key!r}; known: {sorted(known)}")
        config[name] = known[name].check(value, f"config {path}")
    return config


def parse_args(argv: list[str] | None = None, description: str = "", epilog: str = "") -> argparse.Namespace:
    """Flags, then the config, then the defaults; every value checked against the table."""
    parser = _parser(description, epilog)
    args = parser.parse_args(argv)
    try:
        config = read_config(Path(args.config)) if args.config else {}
        for o in OPTIONS:
            value = getattr(args, o.name)
            if value is None:
                value = config.get(o.name, o.default)
            setattr(args, o.name, o.check(value, "option") if value is not None else None)
    except InvalidValueError as exc:
        parser.error(str(exc))
    return args


def markdown() -> str:
    """The README's option list."""
    rows = ["| option | default | meaning |", "|---|---|---|"]
    for o in OPTIONS:
        value = {bool: "", list: " VALUE"}.get(o.kind, f" {o.kind.__name__.upper()}")
        value = " " + "\\|".join(o.choices) if o.choices else value
        default = "" if o.shown_default is None else f"`{o.shown_default}`"
        text = o.help.replace("|", "\\|")  # a bare | would end the table cell
        rows.append(f"| `{o.flag}{value}` | {default} | {text} |")
    return "\n".join(rows)


if __name__ == "__main__":
    print(markdown())
