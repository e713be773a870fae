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

Switches: a ``uniform bool NAME;`` that selects a feature (shadow maps,
lamps, blended mode) can be fixed when the program is built
(``switches={"NAME": False}``): its declaration becomes ``const bool NAME =
false;`` and the compiler drops the code it turns off. That matters on a
SIMD rasteriser such as llvmpipe, which runs both sides of every branch,
taken or not, so a switched-off feature costs as much as a switched-on
one (the default day frame took 2.4x as long with its switches as
uniforms: README, Measured). :class:`ProgramVariants` keeps one program per
set of switch values, with its vertex arrays.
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
_SWITCH = re.compile(r"^(\s*)uniform\s+bool\s+(\w+)\s*;", re.M)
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


def fix_switches(source: str, switches: dict[str, bool]) -> str:
    """``source`` with each ``uniform bool NAME;`` of ``switches`` declared ``const bool NAME = value;`` instead
    (the rest of its line, and so every line number, kept)."""
    def replace(match: re.Match) -> str:
        indent, name = match.groups()
        if name not in switches:
            return match.group(0)
        return f"{indent}const bool {name} = {'true' if switches[name] else 'false'};"

    return _SWITCH.sub(replace, source)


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
                  folders: tuple[Path, ...] = (), switches: dict[str, bool] | None = None) -> moderngl.Program:
    """Compile the program ``program`` from the files ``vertex`` and ``fragment``; cached per context.

    ``folders`` are searched for the files before the engine's own (a
    plugin keeps its shaders beside its module). ``switches`` fixes those
    boolean uniforms at these values (see the module docstring); names the
    program does not declare are ignored.

    Raises :class:`~engine.errors.ShaderError` whose message names the file
    and line of every error.
    """
    sources = {stage: assemble(program, stage, file, generated, hooks, tuple(folders))
               for stage, file in (("vertex", vertex), ("fragment", fragment))}
    if switches:
        sources = {stage: (fix_switches(text, switches), origin) for stage, (text, origin) in sources.items()}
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


class ProgramVariants:
    """One program's variants by switch values, each compiled once with its vertex arrays.

    ``vertex_arrays(program)`` builds the vertex arrays of a new variant
    (the first is the one :meth:`get` callers usually render). :meth:`clear`
    releases them (when the buffers they read are replaced); the compiled
    programs stay in the library's cache.
    """

    def __init__(self, ctx: moderngl.Context, program: str, vertex: str, fragment: str,
                 vertex_arrays, generated: dict[str, str] | None = None, hooks: ShaderHooks | None = None,
                 folders: tuple[Path, ...] = ()) -> None:
        self.ctx, self.name, self.vertex, self.fragment = ctx, program, vertex, fragment
        self.vertex_arrays, self.generated, self.hooks, self.folders = vertex_arrays, generated, hooks, folders
        self._variants: dict[tuple, tuple[moderngl.Program, list[moderngl.VertexArray]]] = {}

    def get(self, switches: dict[str, bool]) -> tuple[moderngl.Program, list[moderngl.VertexArray]]:
        key = tuple(sorted((name, bool(value)) for name, value in switches.items()))
        found = self._variants.get(key)
        if found is None:
            program = build_program(self.ctx, self.name, self.vertex, self.fragment, self.generated, self.hooks,
                                    self.folders, dict(key))
            found = self._variants[key] = (program, list(self.vertex_arrays(program)))
        return found

    def clear(self) -> None:
        for _, arrays in self._variants.values():
            for vao in arrays:
                vao.release()
        self._variants = {}
