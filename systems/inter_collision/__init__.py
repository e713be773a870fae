"""Inter-collision grid (one agent per cell, radii kept apart)."""

from systems.inter_collision.system import CollisionGrid, InterCollision

__all__ = ["CollisionGrid", "InterCollision"]
