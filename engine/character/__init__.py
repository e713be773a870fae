"""Character templates: keyframed meshes with colour regions (procedural or loaded)."""

from engine.character.loader import load_character
from engine.character.model import REGION_NAMES, CharacterModel
from engine.character.procedural import make_walker


def load_template(spec: str, up_axis: str = "y", height: float | None = 1.75) -> CharacterModel:
    """The template named by ``spec``: ``default`` (or ``default:VARIANT``), a keyframe folder or an ``.npz``."""
    if spec == "default" or spec.startswith("default:"):
        return make_walker(variant=spec.partition(":")[2] or "default")
    return load_character(spec, up_axis=up_axis, height=height)


__all__ = ["CharacterModel", "REGION_NAMES", "load_character", "load_template", "make_walker"]
