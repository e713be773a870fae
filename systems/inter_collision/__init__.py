"""Inter-collision grid: a cell list of any number of agents per cell; steering, then steps that overlap nobody."""

from systems.inter_collision.system import CollisionGrid, InterCollision

__all__ = ["CollisionGrid", "InterCollision"]
