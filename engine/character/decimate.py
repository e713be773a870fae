"""A polygon LOD chain of a keyframed template: quadric decimation that keeps one topology for every keyframe.

Keyframe 0 is decimated with fast-simplification (the quadric error
metric), which records its edge collapses; the same collapses are replayed
on every other keyframe, so all keyframes keep sharing one face list and
the animation works as before. Albedo and region follow each vertex to the
one it collapsed into. The thesis compared its impostors with a 4-level
chain (21,414 / 5,070 / 1,876 / 920 triangles: about 100 / 24 / 9 / 4%);
:data:`THESIS_FRACTIONS` asks for the same shares. Needs the ``lod`` extra
(``pip install -e .[lod]``).
"""

from __future__ import annotations

import numpy as np

from engine.character.model import CharacterModel
from engine.errors import InvalidValueError

THESIS_FRACTIONS = (0.25, 0.09, 0.04)


def decimate(model: CharacterModel, fraction: float) -> CharacterModel:
    """``model`` with about ``fraction`` (0..1] of its triangles, every keyframe from the same collapses."""
    if not 0.0 < fraction <= 1.0:
        raise InvalidValueError(f"decimation fraction must be in (0, 1], got {fraction!r}")
    if fraction == 1.0:
        return model
    try:
        import fast_simplification
    except ImportError:
        raise InvalidValueError("a polygon LOD chain needs fast-simplification: pip install -e .[lod]") from None
    faces = model.faces.astype(np.int64)
    first, new_faces, collapses = fast_simplification.simplify(
        model.vertices[0].astype(np.float64), faces, target_reduction=1.0 - fraction, return_collapses=True)
    frames, mapping = [], None
    for k in range(model.keyframes):
        points, replayed_faces, mapping_k = fast_simplification.replay_simplification(
            model.vertices[k].astype(np.float64), faces, collapses)
        if not np.array_equal(replayed_faces, new_faces):
            raise InvalidValueError(f"{model.name}: keyframe {k} did not decimate to the same faces")
        frames.append(points)
        mapping = mapping_k if mapping is None else mapping
    count = len(frames[0])
    albedo = np.ones((count, 3), np.float32)
    region = np.zeros(count, np.uint8)
    albedo[mapping] = model.albedo  # each vertex's attributes go to the vertex it collapsed into
    region[mapping] = model.region
    return CharacterModel(np.stack(frames), new_faces, albedo, region, model.region_names, model.cycle_length,
                          name=f"{model.name}-{round(100 * len(new_faces) / model.triangles)}pct")


def lod_chain(model: CharacterModel, fractions: tuple[float, ...] = THESIS_FRACTIONS) -> list[CharacterModel]:
    """``[model, decimated to each fraction]``, nearest first."""
    return [model, *(decimate(model, f) for f in fractions)]
