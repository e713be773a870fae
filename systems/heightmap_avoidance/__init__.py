"""Heightmap collision avoidance: the thesis' turning rule, tested against the exact walls (no step crosses one)."""

from systems.heightmap_avoidance.system import HeightmapAvoidance

__all__ = ["HeightmapAvoidance"]
