"""The per-instance layout, declared once: row dtype, VAO format, GLSL inputs and the gather.

An :class:`InstanceAttribute` names one per-instance value: its GLSL name,
its source (an agent column, or what the selection picked per agent:
``selection.sample``, the impostor record or polygon keyframe, and
``selection.lod``, the impostor's texture level, and ``selection.row``, the
agent's live row), its component count and type. The
:class:`InstanceLayout` generates from the list:

- the numpy row (``floats`` 4-byte lanes per instance; int attributes are
  stored as int32 bits in their lanes);
- the VAO format for any program (attributes a program does not use
  become padding);
- the GLSL: ``#define INSTANCE_<name>`` for each attribute (shared code
  such as ``crowd_light.glsl`` tests for an optional attribute with
  ``#ifdef``), ``in`` declarations ``in_<name>`` for vertex shaders, flat
  varyings ``i_<name>`` carrying every attribute to the fragment shader,
  and ``forward_instance()``, which the vertex shader calls to fill them;
- the gather of a view's selected rows into instance rows (numba, no
  per-agent Python).

The ``position`` attribute is camera-relative: the column minus the view's
eye, in float64, then float32, so precision does not depend on the distance
from the origin. A plugin adds an attribute with :meth:`InstanceLayout.add`
before the first frame; shaders then read ``in_<name>`` / ``i_<name>``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba as nb
import numpy as np

from engine.errors import InvalidValueError
from engine.gl import buffer_layout

SELECTION_SAMPLE = "selection.sample"
SELECTION_LOD = "selection.lod"
SELECTION_ROW = "selection.row"
_GLSL = {("f", 1): "float", ("f", 2): "vec2", ("f", 3): "vec3", ("f", 4): "vec4",
         ("i", 1): "int", ("i", 2): "ivec2", ("i", 3): "ivec3", ("i", 4): "ivec4"}


@dataclass(frozen=True)
class InstanceAttribute:
    """One per-instance value: ``name`` (GLSL in_<name>), ``source`` column, ``components`` 1-4, kind "f" or "i"."""

    name: str
    source: str
    components: int = 1
    kind: str = "f"
    relative: bool = False  # subtract the view's eye (positions)
    doc: str = ""

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            raise InvalidValueError(f"instance attribute name {self.name!r} is not an identifier")
        if (self.kind, self.components) not in _GLSL:
            raise InvalidValueError(f"instance attribute {self.name!r}: kind {self.kind!r} with "
                                    f"{self.components} components is not supported (f or i, 1-4)")
        if self.relative and (self.kind != "f" or self.components != 3):
            raise InvalidValueError(f"instance attribute {self.name!r}: only 3-float positions can be relative")

    @property
    def glsl_type(self) -> str:
        return _GLSL[self.kind, self.components]


DEFAULT_ATTRIBUTES = (
    InstanceAttribute("position", "position", 3, "f", relative=True, doc="feet, camera-relative, m"),
    InstanceAttribute("heading", "heading", 1, "f", doc="rotation about +Y, rad"),
    InstanceAttribute("sample", SELECTION_SAMPLE, 1, "i", doc="impostor record, or polygon keyframe"),
    InstanceAttribute("lod", SELECTION_LOD, 1, "i", doc="texture level of an impostor, mesh level of a polygon"),
    InstanceAttribute("palette", "palette", 1, "i", doc="row of the palette table"),
)


@dataclass
class InstanceLayout:
    """The world's instance attribute list (a resource); see the module docstring."""

    attributes: list[InstanceAttribute] = field(default_factory=lambda: list(DEFAULT_ATTRIBUTES))

    def add(self, attribute: InstanceAttribute) -> None:
        if any(a.name == attribute.name for a in self.attributes):
            raise InvalidValueError(f"instance attribute {attribute.name!r} is declared twice")
        self.attributes.append(attribute)

    @property
    def floats(self) -> int:
        """4-byte lanes per instance row."""
        return sum(a.components for a in self.attributes)

    def offsets(self) -> dict[str, int]:
        out, lane = {}, 0
        for a in self.attributes:
            out[a.name] = lane
            lane += a.components
        return out

    def empty(self, rows: int) -> np.ndarray:
        """An (rows, floats) float32 instance array."""
        return np.zeros((rows, self.floats), np.float32)

    def vao_format(self, program) -> tuple[str, list[str]]:
        """moderngl buffer format and attribute names for ``program`` (unused attributes as padding)."""
        return buffer_layout(program, [(f"{a.components}{a.kind}", f"in_{a.name}") for a in self.attributes], "/i")

    def vertex_glsl(self) -> str:
        """Inputs, flat varyings and ``forward_instance()`` for a vertex shader."""
        lines = self._defines()
        lines += [f"in {a.glsl_type} in_{a.name};  // {a.doc or a.source}" for a in self.attributes]
        lines += [f"flat out {a.glsl_type} i_{a.name};" for a in self.attributes]
        lines.append("void forward_instance() {")
        lines += [f"    i_{a.name} = in_{a.name};" for a in self.attributes]
        lines.append("}")
        return "\n".join(lines)

    def fragment_glsl(self) -> str:
        """The flat varyings ``i_<name>`` for a fragment shader."""
        return "\n".join(self._defines() + [f"flat in {a.glsl_type} i_{a.name};" for a in self.attributes])

    def _defines(self) -> list[str]:
        """``#define INSTANCE_<name>`` for each attribute, so shared GLSL can use an attribute where it exists."""
        return [f"#define INSTANCE_{a.name}" for a in self.attributes]

    def gather(self, agents, rows: np.ndarray, selection: dict[str, np.ndarray], eye: np.ndarray,
               out: np.ndarray) -> None:
        """Fill ``out[:len(rows)]`` with the instance rows of agent ``rows`` (see the module docstring).

        rows : (m,) int32 live agent rows (checked against the live count);
        selection : the per-agent (n,) int32 arrays named ``selection.*``; eye : (3,) float64.
        """
        m = len(rows)
        if m == 0:
            return
        n = agents.count
        if int(rows.min()) < 0 or int(rows.max()) >= n:
            raise InvalidValueError(f"instance rows outside the live agents 0..{n - 1}")
        as_int = out.view(np.int32)
        for attribute, lane in zip(self.attributes, self.offsets().values()):
            if attribute.source.startswith("selection."):
                if attribute.source not in selection:
                    raise InvalidValueError(f"instance attribute {attribute.name!r}: the selection gives no "
                                            f"{attribute.source!r}; it gives {sorted(selection)}")
                source = selection[attribute.source]
            else:
                source = agents[attribute.source]
            source = source.reshape(len(source), -1)
            if source.shape[1] != attribute.components:
                raise InvalidValueError(f"instance attribute {attribute.name!r} has {attribute.components} "
                                        f"components but its source {attribute.source!r} has {source.shape[1]}")
            if attribute.relative:
                _gather_relative(rows, source, np.asarray(eye, np.float64), out, lane)
            elif attribute.kind == "f":
                _gather(rows, np.ascontiguousarray(source, np.float32), out, lane)
            else:
                _gather(rows, np.ascontiguousarray(source, np.int32), as_int, lane)


@nb.njit(cache=True)
def _gather(rows, source, out, lane):
    k = source.shape[1]
    for i in range(rows.shape[0]):
        r = rows[i]
        for c in range(k):
            out[i, lane + c] = source[r, c]


@nb.njit(cache=True)
def _gather_relative(rows, source, eye, out, lane):
    for i in range(rows.shape[0]):
        r = rows[i]
        for c in range(3):
            out[i, lane + c] = np.float32(np.float64(source[r, c]) - eye[c])
