"""The window's keys, each declared once: the key, the action's name and its help line.

The window binds each action name to a function; H prints this table (and
shows it in the title), so the help never disagrees with the bindings.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Key:
    """``key`` is the glfw key name without ``KEY_`` (``"TAB"``, ``"I"``, ``"F12"``)."""

    key: str
    action: str
    help: str


KEYS: tuple[Key, ...] = (
    Key("H", "help", "print this list of keys"),
    Key("TAB", "camera", "switch the orbit camera (drag to turn, scroll to zoom) and the fly camera "
                         "(W A S D, Q E, drag to look, Shift to run)"),
    Key("I", "impostors", "toggle impostors"),
    Key("P", "polygons", "toggle near polygons"),
    Key("B", "blend", "toggle blended mode (neighbouring samples mixed by angle)"),
    Key("Z", "depth", "toggle per-pixel impostor depth"),
    Key("X", "antialias", "toggle anti-aliased impostor edges (each pixel's coverage from 8 taps)"),
    Key("L", "lamps", "toggle the point lights (lamps and lanterns)"),
    Key("N", "per_pixel", "toggle per-pixel lighting from the baked normals (off: one intensity per agent)"),
    Key("M", "ambient_map", "toggle the ambient map (sky-view factor)"),
    Key("O", "shadows", "toggle the shadows (of the --shadows mode)"),
    Key("COMMA", "sun_earlier", "move the sun 15 minutes earlier (solar time at --latitude, --date)"),
    Key("PERIOD", "sun_later", "move the sun 15 minutes later (solar time at --latitude, --date)"),
    Key("F12", "screenshot", "save a screenshot to out/"),
    Key("ESCAPE", "quit", "quit"),
)


def help_text() -> str:
    return "\n".join(f"{k.key:>7}  {k.help}" for k in KEYS)


def markdown() -> str:
    return "\n".join(f"- `{k.key}`: {k.help}" for k in KEYS)
