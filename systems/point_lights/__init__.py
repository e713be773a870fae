"""Point lights on the crowd: binned by range, summed per agent (the thesis' approximate lighting)."""

from systems.point_lights.system import BinLights, LightGather, gather

__all__ = ["BinLights", "LightGather", "gather"]
