"""Character templates: keyframed meshes with colour regions (procedural or loaded)."""

from engine.character.model import REGION_NAMES, CharacterModel

__all__ = ["CharacterModel", "REGION_NAMES"]
