"""GLSL programs from files: includes, generated code, plugin hooks, errors with file and line.

Shaders live in ``engine/render/shaders/`` (package data). A source file
may contain three directives, each alone on its line:

- ``#include "name.glsl"``: the named file from the same folder (once per
  program; a second include of the same file is skipped);
- ``#generated NAME``: code the engine generates for this program (the
  instance attribute declarations, the view layout's blend function);
- ``#hook NAME``: the code of every :class:`ShaderHook` registered for
  that point, in registration order (nothing when none is).

Each output line remembers the file and line it came from, so a compile
error reads ``impostor.frag:42: error: ...`` (hook code is named after its
owner). Compiled programs are cached per context by their final sources.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import moderngl

from engine.errors import InvalidValueError, ShaderError

STAGES = ("vertex", "fragment")
_DIRECTIVE = re.compile(r'^\s*#(include|generated|hook)\s+"?([\w.]+)"?\s*$')
_ERROR_LINE = re.compile(r"\b0[:(](\d+)\)?(\(\d+\))?")


@dataclass(frozen=True)
class ShaderHook:
    """GLSL ``code`` inserted at ``point`` of ``stage`` in the named ``programs`` (empty: every program)."""

    stage: str
    point: str
    code: str
    programs: tuple[str, ...] = ()
    owner: str = "hook"

    def __post_init__(self) -> None:
        if self.stage not in STAGES:
            raise InvalidValueError(f"shader hook stage must be one of {STAGES}, got {self.stage!r}")
        if not self.point.isidentifier():
            raise InvalidValueError(f"shader hook point {self.point!r} is not an identifier")

    def applies_to(self, program: str) -> bool:
        return not self.programs or program in self.programs


@dataclass
class ShaderHooks:
    """The world's resource of registered hooks; plugins :meth:`add` to it before the first frame."""

    hooks: list[ShaderHook] = field(default_factory=list)

    def add(self, *hooks: ShaderHook) -> None:
        self.hooks.extend(hooks)

    def code(self, program: str, stage: str, point: str) -> list[ShaderHook]:
        return [h for h in self.hooks if h.stage == stage and h.point == point and h.applies_to(program)]


def read_shader(name: str, folders: tuple[Path, ...] = ()) -> str:
    """Text of shader file ``name``: from ``folders`` first (a plugin's own), then ``engine/render/shaders``."""
    for folder in folders:
        if (Path(folder) / name).is_file():
            return (Path(folder) / name).read_text()
    try:
        return (resources.files("engine.render") / "shaders" / name).read_text()
    except FileNotFoundError:
        where = ", ".join([*(str(f) for f in folders), "engine/render/shaders"])
        raise ShaderError(f"no shader file {name!r} in {where}") from None


def assemble(program: str, stage: str, name: str, generated: dict[str, str] | None = None,
             hooks: ShaderHooks | None = None, folders: tuple[Path, ...] = ()) -> tuple[str, list[tuple[str, int]]]:
    """Final source of one stage and, per output line, its (file, line) origin."""
    generated = generated or {}
    lines: list[str] = []
    origin: list[tuple[str, int]] = []
    included: set[str] = set()

    def emit(text: str, source: str) -> None:
        for number, line in enumerate(text.splitlines(), 1):
            match = _DIRECTIVE.match(line)
            if match is None:
                lines.append(line)
                origin.append((source, number))
                continue
            kind, arg = match.groups()
            if kind == "include":
                if arg not in included:
                    included.add(arg)
                    emit(read_shader(arg, folders), arg)
            elif kind == "generated":
                if arg not in generated:
                    raise ShaderError(f"{source}:{number}: no generated code named {arg!r} for program {program!r}")
                emit(generated[arg], f"<generated {arg}>")
            else:
                for hook in (hooks.code(program, stage, arg) if hooks is not None else []):
                    emit(hook.code, f"<{hook.owner} hook {arg}>")

    included.add(name)
    emit(read_shader(name, folders), name)
    return "\n".join(lines) + "\n", origin


def _locate(log: str, origin: list[tuple[str, int]]) -> str:
    def replace(match: re.Match) -> str:
        line = int(match.group(1))
        if 1 <= line <= len(origin):
            source, number = origin[line - 1]
            return f"{source}:{number}"
        return match.group(0)

    return _ERROR_LINE.sub(replace, log)


_cache: dict[tuple[int, str, str], moderngl.Program] = {}


def build_program(ctx: moderngl.Context, program: str, vertex: str, fragment: str,
                  generated: dict[str, str] | None = None, hooks: ShaderHooks | None = None,
                  folders: tuple[Path, ...] = ()) -> moderngl.Program:
    """Compile the program ``program`` from the files ``vertex`` and ``fragment``; cached per context.

    ``folders`` are searched for the files before the engine's own (a
    plugin keeps its shaders beside its module).

    Raises :class:`~engine.errors.ShaderError` whose message names the file
    and line of every error.
    """
    sources = {stage: assemble(program, stage, file, generated, hooks, tuple(folders))
               for stage, file in (("vertex", vertex), ("fragment", fragment))}
    key = (id(ctx), sources["vertex"][0], sources["fragment"][0])
    cached = _cache.get(key)
    if cached is not None and cached.ctx is ctx:
        return cached
    try:
        compiled = ctx.program(vertex_shader=sources["vertex"][0], fragment_shader=sources["fragment"][0])
    except moderngl.Error as exc:
        text = str(exc)
        parts = re.split(r"^(vertex_shader|fragment_shader)\s*\n=+\s*$", text, flags=re.M)
        if len(parts) > 1:
            messages = [_locate(body.strip(), sources[stage.split("_")[0]][1])
                        for stage, body in zip(parts[1::2], parts[2::2])]
            text = "\n".join(messages)
        raise ShaderError(f"program {program!r} ({vertex} + {fragment}) failed to build:\n{text}") from None
    _cache[key] = compiled
    return compiled
