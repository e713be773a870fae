"""The ambient intensity map on the crowd: each agent's sky-view factor (the thesis' ambient map)."""

from systems.ambient_light.system import AmbientLookup

__all__ = ["AmbientLookup"]
