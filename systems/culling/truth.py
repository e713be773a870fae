"""The culling's independent truth: every agent drawn with its id, no occlusion culling, and read back.

:class:`AgentIdPlugin` (add it after the render plugin, to a world with no
other passes) declares an ``agent_id`` instance attribute (the agent's
live row) and shader hooks that end the impostor and polygon fragment
shaders by writing ``row + 1`` as exact 8-bit RGB, and the city's by
writing 0, over a black clear. Everything else is the real frame: the
same selection (frustum culling, polygons near, impostor samples), the
same alpha test and per-pixel depth, the same city depths. Row ids up to
2^24 - 2 fit.

:func:`visible_rows` draws one frame so and returns which agents showed
at least one pixel; a culler that removed one of them made a false cull.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from engine.errors import InvalidValueError
from engine.render.frame import Views
from engine.render.instances import SELECTION_ROW, InstanceAttribute, InstanceLayout
from engine.render.shader_library import ShaderHook, ShaderHooks

MAX_ID = (1 << 24) - 2
ID_COLOUR = """
    colour = vec4(float((i_agent_id + 1) & 255), float(((i_agent_id + 1) >> 8) & 255),
                  float(((i_agent_id + 1) >> 16) & 255), 255.0) / 255.0 + vec4(min(colour.rgb, vec3(0.0)), 0.0);
"""
# the min(colour, 0) terms (0 for lit colours) keep the shading alive: a constant colour would let the compiler
# drop uniforms the draws set unconditionally (the palettes; unused vertex inputs are padding now)
CITY_BLACK = "    colour = vec4(min(colour.rgb, vec3(0.0)), 1.0);\n"


@dataclass
class AgentIdPlugin:
    """Agents drawn as their ids (see the module docstring)."""

    def build(self, world) -> None:
        world.resource(InstanceLayout).add(InstanceAttribute("agent_id", SELECTION_ROW, 1, "i",
                                                             doc="live row, for the id buffer"))
        world.resource(ShaderHooks).add(
            ShaderHook("fragment", "fragment_end", ID_COLOUR, ("impostor", "polygon"), owner="agent ids"),
            ShaderHook("fragment", "fragment_end", CITY_BLACK, ("city",),
                       owner="agent ids"))
        for view in world.resource(Views):
            view.clear_colour = (0.0, 0.0, 0.0)


def decode(image: np.ndarray) -> np.ndarray:
    """Agent rows (h, w) int64 of an id image (h, w, 3) uint8; -1 where no agent shows."""
    image = np.asarray(image, np.int64)
    return image[..., 0] + (image[..., 1] << 8) + (image[..., 2] << 16) - 1


def visible_rows(world, view: str = "main") -> np.ndarray:
    """Draw one frame (dt 0) of an AgentIdPlugin world and return (n,) bool: agents with a visible pixel."""
    n = world.agents.count
    if n > MAX_ID:
        raise InvalidValueError(f"the id buffer holds at most {MAX_ID} agents, the world has {n}")
    world.step(0.0)
    ids = decode(world.resource(Views)[view].target.read())
    shown = np.zeros(n, bool)
    rows = np.unique(ids[ids >= 0])
    if len(rows) and rows.max() >= n:
        raise InvalidValueError("the id buffer holds an id beyond the live agents: is another pass drawing colour?")
    shown[rows] = True
    return shown
