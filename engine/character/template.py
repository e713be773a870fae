"""A character from a spec string: the walker, a keyframe folder, a character ``.npz`` or a baked database.

See :mod:`engine.character.spec` for the spec syntax and where options
come from. A baked impostor database (``python -m engine.bake``) brings its
own source model, so it is used as it is; options cannot change it.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from engine.character.loader import load_character
from engine.character.model import CharacterModel
from engine.character.procedural import CROWD, make_walker
from engine.character.spec import CharacterOptions, parse_character, resolve
from engine.errors import InvalidValueError
from engine.impostor.database import DatabaseError, ImpostorDatabase, is_database
from engine.render.templates import TemplateSource

MIXED_CROWD = "crowd"  # the spec of the walker's mixed bodies


def load_template(spec: str, defaults: CharacterOptions = CharacterOptions()
                  ) -> tuple[CharacterModel, ImpostorDatabase | None]:
    """(model, baked database or None) named by ``spec``; ``defaults`` apply where the spec gives no option
    (a ``weight`` is not the model's: see :func:`load_templates`)."""
    path_text, options = parse_character(spec)
    options = replace(options, weight=None)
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


def load_templates(specs: list[str] | tuple[str, ...] | str,
                   defaults: CharacterOptions = CharacterOptions()) -> tuple[TemplateSource, ...]:
    """The templates of a crowd: one per spec (``crowd``: the walker's mixed bodies), each with its ``weight``
    (default 1; ``crowd:weight=W`` shares W among its bodies). Databases are None where the crowd must bake."""
    specs = [specs] if isinstance(specs, str) else list(specs)
    if not specs:
        raise InvalidValueError("a crowd needs at least one character")
    out: list[TemplateSource] = []
    for spec in specs:
        path_text, options = parse_character(spec)
        weight = 1.0 if options.weight is None else options.weight
        if path_text == MIXED_CROWD:
            if replace(options, weight=None).given():
                raise InvalidValueError(f"the mixed crowd takes only a weight ({spec!r})")
            out += [TemplateSource(make_walker(variant=v), None, weight / len(CROWD)) for v in CROWD]
            continue
        model, db = load_template(spec, defaults)
        out.append(TemplateSource(model, db, weight))
    if sum(s.weight for s in out) <= 0:
        raise InvalidValueError(f"the characters' weights {[s.weight for s in out]} must not all be 0")
    return tuple(out)
