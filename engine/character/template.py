"""A character from a spec string: the walker, a keyframe folder, a character ``.npz`` or a baked database.

See :mod:`engine.character.spec` for the spec syntax and where options
come from. A baked impostor database (``python -m engine.bake``) brings its
own source model, so it is used as it is; options cannot change it.
"""

from __future__ import annotations

from pathlib import Path

from engine.character.loader import load_character
from engine.character.model import CharacterModel
from engine.character.procedural import make_walker
from engine.character.spec import CharacterOptions, parse_character, resolve
from engine.errors import InvalidValueError
from engine.impostor.database import DatabaseError, ImpostorDatabase, is_database


def load_template(spec: str, defaults: CharacterOptions = CharacterOptions()
                  ) -> tuple[CharacterModel, ImpostorDatabase | None]:
    """(model, baked database or None) named by ``spec``; ``defaults`` apply where the spec gives no option."""
    path_text, options = parse_character(spec)
    if path_text == "default" or path_text.startswith("default:"):
        if options.given():
            raise InvalidValueError(f"the procedural walker takes no options ({spec!r}); use default:VARIANT")
        return make_walker(variant=path_text.partition(":")[2] or "default"), None
    path = Path(path_text)
    if path.suffix.lower() == ".npz" and path.is_file() and is_database(path):
        if options.given():
            raise InvalidValueError(f"{path_text!r} is a baked impostor database: options {options.given()} "
                                    f"cannot change it (bake again from the source model)")
        db = ImpostorDatabase.load(path)
        if db.model is None:
            raise DatabaseError(f"{path_text!r} was baked without its source model: bake it again to use it here")
        return db.model, db
    o = resolve(path, options, defaults)
    return load_character(path, up_axis=o.up, height=o.height, scale=o.scale, yaw_deg=o.yaw,
                          cycle_length=o.cycle_length), None
