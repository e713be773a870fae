"""Several character templates in one crowd: their databases merged into one, templates as blocks of keyframes.

A crowd of T templates of K keyframes each is drawn from one impostor
database of T * K keyframes: template t's keyframe k is merged keyframe
``t * K + k``, so its records are ``(t * K + k) * views + view`` and every
consumer of the database (selection, texture levels, the sample table, the
fake shadows) works unchanged; selection adds ``template * K`` to the
keyframe it picks. All pages share one texture array, so one instanced
draw still covers every visible impostor of a view, whatever the mix.

Templates must agree on what the draw shares: the view layout (so the
samples mean the same directions), the kept keyframe count, the bake image
size and the region names (one palette table). A database baked otherwise
is refused with :class:`TemplateMismatchError` naming the template and the
difference. Each template keeps its own bounding sphere: the sample table
carries it per record (the baked depth is scaled by that template's
radius), and the crowd's culling sphere encloses all of them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from engine.character.model import CharacterModel
from engine.errors import InvalidValueError
from engine.impostor.database import RECORD_ARRAYS, ImpostorDatabase


class TemplateMismatchError(InvalidValueError):
    """Templates whose databases cannot share one draw (layout, keyframes, image size or regions differ)."""


@dataclass(frozen=True)
class TemplateSource:
    """A template asked for: its model, its baked database (None: bake or read the cache) and its mix weight."""

    model: CharacterModel
    db: ImpostorDatabase | None = None
    weight: float = 1.0


@dataclass(frozen=True)
class TemplateMember:
    """One template of a crowd: its polygon model, impostor database, polygon LOD chain and mix weight."""

    model: CharacterModel
    db: ImpostorDatabase
    lods: tuple[CharacterModel, ...] = ()
    weight: float = 1.0

    def __post_init__(self) -> None:
        if isinstance(self.weight, bool) or not (np.isfinite(self.weight) and self.weight >= 0):
            raise InvalidValueError(f"template {self.model.name!r}: weight must be finite and >= 0, "
                                    f"got {self.weight!r}")
        kept = self.db.params["kept_keyframes"]
        if max(kept) >= self.model.keyframes or len(self.db.region_names) > len(self.model.region_names):
            raise TemplateMismatchError(
                f"the impostor database (keyframes {kept}, {len(self.db.region_names)} regions) was not baked from "
                f"{self.model.name!r} ({self.model.keyframes} keyframes, {len(self.model.region_names)} regions)")

    @property
    def meshes(self) -> tuple[CharacterModel, ...]:
        """The polygon LOD chain: the model, then its decimated copies."""
        return (self.model, *self.lods)


def check_compatible(members: tuple[TemplateMember, ...]) -> None:
    """Raise :class:`TemplateMismatchError` unless every member can share the first one's draw."""
    if not members:
        raise InvalidValueError("a crowd needs at least one template")
    first = members[0].db
    for t, member in enumerate(members[1:], start=1):
        db, name = member.db, member.model.name
        checks = (
            ("view layout", first.layout.params(), db.layout.params()),
            ("kept keyframe count", first.keyframes, db.keyframes),
            ("bake image size (px)", first.params["image_size"], db.params["image_size"]),
            ("region names", first.region_names, db.region_names),
            ("polygon LOD chain length", len(members[0].lods), len(member.lods)),
        )
        for what, want, got in checks:
            if want != got:
                raise TemplateMismatchError(
                    f"template {t} ({name!r}) was baked with {what} {got!r}, template 0 ({members[0].model.name!r}) "
                    f"with {want!r}: bake every template of a crowd with the same layout, keyframes and image size")
    if sum(m.weight for m in members) <= 0:
        raise InvalidValueError("template weights must not all be 0")


def merge_databases(dbs: list[ImpostorDatabase]) -> ImpostorDatabase:
    """One database holding ``dbs`` as blocks of keyframes (see the module docstring); one database is returned
    as it is. The merged centre and radius are a sphere around every template's; params are the first's, with
    the kept keyframes of all."""
    if len(dbs) == 1:
        return dbs[0]
    first = dbs[0]
    arrays: dict[str, list[np.ndarray]] = {name: [] for name in RECORD_ARRAYS}
    pages, records = 0, 0
    for db in dbs:
        for name in RECORD_ARRAYS:
            value = getattr(db, name)
            if name == "page":
                value = np.where(value >= 0, value.astype(np.int64) + pages, -1).astype(db.page.dtype)
            elif name == "source":
                value = value.astype(np.int64) + records
            arrays[name].append(value)
        pages += len(db.albedo_pages)
        records += db.count
    if pages > np.iinfo(np.int16).max:
        raise InvalidValueError(f"{len(dbs)} templates hold {pages} pages; at most {np.iinfo(np.int16).max} fit")
    centre_y, radius = enclosing_sphere(np.array([db.centre for db in dbs]), np.array([db.radius for db in dbs]))
    centre = np.array([0.0, centre_y, 0.0])
    params = dict(first.params, kept_keyframes=[k for db in dbs for k in db.params["kept_keyframes"]])
    merged = {name: np.concatenate(values) for name, values in arrays.items()}
    merged["page"] = merged["page"].astype(np.int16)
    merged["source"] = merged["source"].astype(np.int32)
    return ImpostorDatabase(
        layout=first.layout, keyframes=first.keyframes * len(dbs), params=params, centre=centre, radius=radius,
        region_names=first.region_names, cycle_length=first.cycle_length,
        albedo_pages=[p for db in dbs for p in db.albedo_pages], normal_pages=[p for db in dbs for p in db.normal_pages],
        info={"templates": len(dbs)}, **merged)


def enclosing_sphere(centres: np.ndarray, radii: np.ndarray) -> tuple[float, float]:
    """(centre height, radius) of a sphere on the +Y axis that holds the spheres (T, 3) ``centres``, (T,) ``radii``."""
    centres, radii = np.asarray(centres, np.float64).reshape(-1, 3), np.asarray(radii, np.float64).reshape(-1)
    low, high = (centres[:, 1] - radii).min(), (centres[:, 1] + radii).max()
    y = 0.5 * (low + high)
    reach = np.hypot(np.hypot(centres[:, 0], centres[:, 2]), centres[:, 1] - y) + radii
    return float(y), float(reach.max())


def assign_templates(weights: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n,) int32 template rows drawn in proportion to ``weights`` (T,), exactly: the counts are the rounded shares
    (largest remainders), in a random order, so a 30% template gets 30% of any crowd, not 30% on average."""
    w = np.asarray(weights, np.float64)
    share = w / w.sum() * n
    counts = np.floor(share).astype(np.int64)
    counts[np.argsort(-(share - counts), kind="stable")[: n - int(counts.sum())]] += 1
    rows = np.repeat(np.arange(len(w), dtype=np.int32), counts)
    return rng.permutation(rows).astype(np.int32)
