"""Cache of baked databases, keyed by the template's content and the bake settings.

``cached_bake`` returns the database stored under the key, or bakes and
stores it (atomically) when there is none or the stored file is unusable
(any defect: it is baked again and replaced, with a one-line notice).
The cache folder is ``$THRONG_CACHE_DIR`` or ``~/.cache/throng``.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from dataclasses import asdict
from pathlib import Path

from engine.atomic import remove_stale_temporaries
from engine.character.model import CharacterModel
from engine.impostor.baker import BAKER_VERSION, BakeParams, bake
from engine.impostor.database import VERSION, DatabaseError, ImpostorDatabase
from engine.impostor.layouts import LatLongLayout, ViewLayout
from engine.paths import cache_dir


def bake_key(model: CharacterModel, layout: ViewLayout, params: BakeParams) -> str:
    """Hex key over the template content, the layout, the parameters and the format versions."""
    spec = {"model": model.content_hash(), "layout": layout.params(), "params": asdict(params),
            "baker": BAKER_VERSION, "format": VERSION}
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()


def cached_bake(model: CharacterModel, layout: ViewLayout | None = None, params: BakeParams | None = None,
                folder: str | os.PathLike | None = None, progress: bool = True) -> ImpostorDatabase:
    """The cached database for (model, layout, params), baking it on a miss."""
    layout = layout or LatLongLayout()
    params = params or BakeParams()
    path = Path(folder or cache_dir()) / f"{_safe(model.name)}-{bake_key(model, layout, params)[:20]}.impostors.npz"
    if path.parent.is_dir():
        remove_stale_temporaries(path.parent)  # bakes killed mid-write
    if path.exists():
        try:
            db = ImpostorDatabase.load(path)
            db.info["cache"] = {"path": str(path), "hit": True}
            return db
        except DatabaseError as exc:
            print(f"throng: cached impostors unusable, baking again ({exc})", file=sys.stderr)
    db = bake(model, layout, params, progress=progress)
    db.save(path)
    db.info["cache"] = {"path": str(path), "hit": False}
    return db


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name) or "template"
