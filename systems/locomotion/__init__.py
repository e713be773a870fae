"""Locomotion: integrate steps, stand on the heightmap, animate by distance."""

from systems.locomotion.system import Gait, Locomotion

__all__ = ["Gait", "Locomotion"]
