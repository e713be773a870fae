"""Occlusion culling of the crowd (the thesis' 2.5D kd-tree and occlusion horizon, and a Hi-Z alternative)."""

from systems.culling.system import (METHODS, CullingGain, CullingPlugin, CullingSettings, CullingStats,
                                    OcclusionCulling)

__all__ = ["METHODS", "CullingGain", "CullingPlugin", "CullingSettings", "CullingStats", "OcclusionCulling"]
