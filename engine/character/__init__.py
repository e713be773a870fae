"""Character templates: keyframed meshes with colour regions (procedural or loaded).

``engine.character.template.load_template`` reads any spec (walker, folder,
.npz, baked database) with its options.
"""

from engine.character.loader import load_character
from engine.errors import AssetWarning
from engine.character.model import REGION_NAMES, CharacterModel
from engine.character.procedural import make_walker
from engine.character.spec import CharacterOptions, parse_character

__all__ = ["AssetWarning", "CharacterModel", "CharacterOptions", "REGION_NAMES", "load_character", "make_walker",
           "parse_character"]
