"""Heightmap collision avoidance (turn away from steps higher than max_step)."""

from systems.heightmap_avoidance.system import HeightmapAvoidance

__all__ = ["HeightmapAvoidance"]
