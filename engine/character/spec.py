"""Which character, and how to read it: ``PATH:up=z,yaw=-90,height=1.75``, ``character.toml``, defaults.

Assets come Z-up, facing +X, in centimetres; these options turn them into
the engine's frame (Y up, facing +Z, metres). Where the options come from,
first found wins:

1. the character spec itself (``hero/:up=z,yaw=-90`` on the command line);
2. options given for every character (``--character-up`` etc., the bake
   CLI's ``--up``/``--yaw``/...);
3. ``character.toml`` inside a keyframe folder (or beside an ``.npz``:
   ``NAME.toml``), keys ``up``, ``yaw``, ``height``, ``scale``,
   ``cycle_length``;
4. the defaults: up ``y``, yaw 0, height 1.75 m (unless a scale is given).

``height`` is the height of the tallest keyframe (a crouched first frame
does not shrink the model); ``scale`` multiplies instead (0.01 for cm);
``cycle_length`` is the metres walked per animation cycle; ``weight`` is
the character's share of a crowd of several (``hero/:weight=0.3``; default
1, shares are relative).

``default`` and ``default:VARIANT`` name the procedural walker, ``crowd``
its mixed set of bodies (procedural.CROWD, equal shares); a path to a
baked impostor database (``.npz`` from ``python -m engine.bake``) gives that
database and the source model stored in it.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, fields, replace
from pathlib import Path

from engine.errors import InvalidValueError

UP_AXES = ("x", "y", "z")
DEFAULT_HEIGHT = 1.75


@dataclass(frozen=True)
class CharacterOptions:
    """Options of one character; None means not given (see the module docstring)."""

    up: str | None = None
    yaw: float | None = None
    height: float | None = None
    scale: float | None = None
    cycle_length: float | None = None
    weight: float | None = None  # its share of a crowd of several templates (not a shape option)

    def __post_init__(self) -> None:
        if self.up is not None and self.up not in UP_AXES:
            raise InvalidValueError(f"character up axis must be one of {list(UP_AXES)}, got {self.up!r}")
        for name in ("yaw", "height", "scale", "cycle_length", "weight"):
            value = getattr(self, name)
            if value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise InvalidValueError(f"character {name} must be a finite number, got {value!r}")
            if name in ("height", "scale") and value <= 0:
                raise InvalidValueError(f"character {name} must be > 0, got {value!r}")
            if name in ("cycle_length", "weight") and value < 0:
                raise InvalidValueError(f"character {name} must be >= 0, got {value!r}")
            object.__setattr__(self, name, float(value))

    def over(self, lower: CharacterOptions) -> CharacterOptions:
        """These options, with the ones not given taken from ``lower`` (a height given here drops a lower
        scale and the other way round: they are two ways to say one thing)."""
        if self.height is not None:
            lower = replace(lower, scale=None)
        if self.scale is not None:
            lower = replace(lower, height=None)
        return replace(lower, **self.given())

    def given(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) is not None}

    @classmethod
    def from_mapping(cls, values: dict, where: str) -> CharacterOptions:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise InvalidValueError(f"{where}: unknown character option(s) {unknown}; known: {sorted(known)}")
        try:
            return cls(**values)
        except InvalidValueError as exc:
            raise InvalidValueError(f"{where}: {exc}") from None


def parse_character(spec: str) -> tuple[str, CharacterOptions]:
    """Split ``PATH:key=value,...`` into the path and its options (``default:tall`` is a walker variant)."""
    if not isinstance(spec, str) or not spec:
        raise InvalidValueError(f"character spec must be a non-empty string, got {spec!r}")
    path, sep, tail = spec.rpartition(":")
    if not sep or "=" not in tail:
        return spec, CharacterOptions()
    values: dict[str, object] = {}
    for item in tail.split(","):
        key, eq, raw = item.partition("=")
        key = key.strip().replace("-", "_")
        if not eq or not key:
            raise InvalidValueError(f"character spec {spec!r}: {item!r} is not key=value")
        raw = raw.strip()
        if key == "up":
            values[key] = raw.lower()
        else:
            try:
                values[key] = float(raw)
            except ValueError:
                raise InvalidValueError(f"character spec {spec!r}: {key}={raw!r} is not a number") from None
    return path, CharacterOptions.from_mapping(values, f"character spec {spec!r}")


def options_file(path: Path) -> Path | None:
    """``character.toml`` in a keyframe folder, or ``NAME.toml`` beside an ``.npz``; None if there is none."""
    candidate = path / "character.toml" if path.is_dir() else path.with_suffix(".toml")
    return candidate if candidate.is_file() else None


def read_options_file(path: Path) -> CharacterOptions:
    """The options of a character's TOML file (see :func:`options_file`); empty when it has none."""
    file = options_file(path)
    if file is None:
        return CharacterOptions()
    try:
        values = tomllib.loads(file.read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InvalidValueError(f"cannot read character options {str(file)!r}: {exc}") from None
    return CharacterOptions.from_mapping(values, str(file))


def resolve(path: Path, *given: CharacterOptions) -> CharacterOptions:
    """Options in force for ``path``: ``given`` in order (first wins), then its TOML file, then the defaults."""
    merged = read_options_file(path)
    for options in reversed(given):
        merged = options.over(merged)
    defaults = CharacterOptions(up="y", yaw=0.0, height=None if merged.scale is not None else DEFAULT_HEIGHT)
    return merged.over(defaults)
