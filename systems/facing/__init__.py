"""Facing: each body turns towards the way it walks (its goal's way while held up)."""

from systems.facing.system import Facing

__all__ = ["Facing"]
