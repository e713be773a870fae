"""The buildings' shadow on the crowd: the shadow height map and each agent's covered fraction and shadow line."""

from systems.shadow_coverage.system import ShadowCoverage, ShadowHeights, classes

__all__ = ["ShadowCoverage", "ShadowHeights", "classes"]
