"""Fuzzing the inputs a user hands the engine: database bytes, snapshots, TOML configs, GeoJSON, keyframe folders.

Seeded (derandomised) hypothesis runs, bounded in examples. Each example
must end in success or in the engine's own error naming the problem; never
another exception, never a changed file, never a changed world.
"""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from engine import EngineError, World
from engine.character.loader import load_character
from engine.character.procedural import WalkerSpec, make_walker
from engine.city.model import load_city
from engine.impostor.baker import BakeParams, bake
from engine.impostor.database import DatabaseError, ImpostorDatabase, _checksum
from engine.impostor.layouts import LatLongLayout
from game.options import OPTIONS, read_config

FUZZ = settings(derandomize=True, deadline=None, max_examples=300,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


@pytest.fixture(scope="module")
def database_bytes(tmp_path_factory):
    model = make_walker(WalkerSpec(detail=6, keyframes=2))
    db = bake(model, LatLongLayout(8, 3), BakeParams(image_size=24, distance=10.0), progress=False)
    path = tmp_path_factory.mktemp("db") / "small.npz"
    db.save(path)
    return path.read_bytes()


@settings(FUZZ, max_examples=2000)
@pytest.mark.filterwarnings("ignore::DeprecationWarning")
@given(data=st.data())
def test_damaged_database_bytes_give_database_errors_only(database_bytes, tmp_path_factory, data):
    raw = bytearray(database_bytes)
    flips = data.draw(st.lists(st.tuples(st.integers(0, len(raw) - 1), st.integers(1, 255)), min_size=1, max_size=3))
    for offset, xor in flips:
        raw[offset] ^= xor
    if data.draw(st.booleans()):
        raw = raw[: data.draw(st.integers(0, len(raw)))]
    path = tmp_path_factory.mktemp("flip") / "db.npz"
    path.write_bytes(bytes(raw))
    digest = hashlib.sha256(bytes(raw)).hexdigest()
    try:
        ImpostorDatabase.load(path)
    except DatabaseError:
        pass
    assert hashlib.sha256(path.read_bytes()).hexdigest() == digest, "loading never writes"


FORGERIES = {
    "page": lambda a: a["page"].__setitem__(0, 999),
    "uv": lambda a: a["uv"].__setitem__((1, 0), np.nan),
    "source": lambda a: a["source"].__setitem__(2, -7),
    "rect": lambda a: a["rect"].__setitem__((int(np.flatnonzero(a["page"] >= 0)[0]), 2), 10**6),
    "corners": lambda a: a["corners"].__setitem__((0, 0, 0), np.inf),
    "model_faces": lambda a: a["model_faces"].__setitem__((0, 0), 10**7),
}


@pytest.mark.parametrize("field", sorted(FORGERIES))
def test_forged_contents_with_valid_checksums_are_refused(database_bytes, tmp_path, field):
    (tmp_path / "ok.npz").write_bytes(database_bytes)
    arrays = dict(np.load(tmp_path / "ok.npz"))
    header = json.loads(bytes(arrays.pop("header")).decode())
    arrays = {k: v.copy() for k, v in arrays.items()}
    FORGERIES[field](arrays)
    header["checksums"] = {k: _checksum(v) for k, v in arrays.items()}
    arrays["header"] = np.frombuffer(json.dumps(header).encode(), np.uint8)
    np.savez(tmp_path / "forged.npz", **arrays)
    with pytest.raises(DatabaseError, match="forged.npz"):
        ImpostorDatabase.load(tmp_path / "forged.npz")


@pytest.mark.parametrize("header_change", [
    lambda h: h.update(pages="2"), lambda h: h.update(keyframes=None), lambda h: h.update(layout=[1, 2]),
    lambda h: h.update(layout={"kind": "latlong", "azimuths": -1, "elevations": 3}),
    lambda h: h.update(params={"kept_keyframes": "all"}), lambda h: h.update(radius="big"),
    lambda h: h["params"].update(kept_keyframes=[0, 99]), lambda h: h.update(model={"name": 1}),
])
def test_forged_headers_are_refused(database_bytes, tmp_path, header_change):
    (tmp_path / "ok.npz").write_bytes(database_bytes)
    arrays = dict(np.load(tmp_path / "ok.npz"))
    header = json.loads(bytes(arrays.pop("header")).decode())
    header_change(header)
    arrays["header"] = np.frombuffer(json.dumps(header).encode(), np.uint8)
    np.savez(tmp_path / "forged.npz", **arrays)
    with pytest.raises(DatabaseError):
        ImpostorDatabase.load(tmp_path / "forged.npz")


def test_an_array_file_renamed_npz_is_a_database_error(tmp_path):
    np.save(tmp_path / "x.npy", np.zeros(3))
    (tmp_path / "x.npy").rename(tmp_path / "x.npz")
    with pytest.raises(DatabaseError, match="single array"):
        ImpostorDatabase.load(tmp_path / "x.npz")


def test_a_corrupt_cache_file_is_baked_again_and_replaced(tmp_path, capsys):
    from engine.impostor.cache import cached_bake

    model = make_walker(WalkerSpec(detail=6, keyframes=2))
    params = BakeParams(image_size=24, distance=10.0)
    first = cached_bake(model, LatLongLayout(8, 3), params, folder=tmp_path, progress=False)
    path = next(tmp_path.glob("*.impostors.npz"))
    raw = bytearray(path.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    path.write_bytes(bytes(raw))
    again = cached_bake(model, LatLongLayout(8, 3), params, folder=tmp_path, progress=False)
    assert "baking again" in capsys.readouterr().err and again.info["cache"]["hit"] is False
    assert ImpostorDatabase.load(path).count == first.count, "the damaged file was replaced by a good one"


# -- snapshots ------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def snapshot(tmp_path_factory):
    from components import Column

    world = World(seed=5, capacity=16, columns=[Column("goal", np.int32, (), 0, "index", low=0, high=3),
                                                Column("radius", np.float32, (), 0.3, "m", low=0.0)])
    world.spawn(6, position=np.arange(18, dtype=np.float32).reshape(6, 3))
    path = tmp_path_factory.mktemp("snap") / "w.npz"
    world.save(path)
    world.close()
    return dict(np.load(path))


def mutate(draw, array: np.ndarray) -> np.ndarray:
    kind = draw(st.sampled_from(["value", "shape", "dtype", "empty"]))
    if kind == "shape":
        return np.resize(array, draw(st.sampled_from([(0,), (len(array) + 1,), (len(array), 2), (1, 1, 1)])))
    if kind == "dtype":
        return array.astype(draw(st.sampled_from([np.float64, np.int8, np.bool_, np.uint8])))
    if kind == "empty":
        return array[:0]
    out = array.copy()
    if out.size:
        flat = out.reshape(-1)
        index = draw(st.integers(0, flat.size - 1))
        if out.dtype.kind == "f":
            flat[index] = draw(st.sampled_from([np.nan, np.inf, -1e30, 1e30, -1.0]))
        elif out.dtype.kind in "iu":
            flat[index] = np.array(draw(st.sampled_from([-1, 2**30, 255, 7]))).astype(out.dtype)  # wraps, as a flip
    return out


@FUZZ
@given(data=st.data())
def test_damaged_snapshots_give_snapshot_errors_and_leave_the_world_alone(snapshot, tmp_path_factory, data):
    from components import Column

    arrays = dict(snapshot)
    for key in data.draw(st.lists(st.sampled_from(sorted(arrays)), min_size=1, max_size=2, unique=True)):
        arrays[key] = mutate(data.draw, arrays[key])
    path = tmp_path_factory.mktemp("bad") / "w.npz"
    np.savez(path, **arrays)
    world = World(seed=1, capacity=4, columns=[Column("goal", np.int32, (), 0, "index", low=0, high=3),
                                               Column("radius", np.float32, (), 0.3, "m", low=0.0)])
    world.spawn(2)
    world.step(0.1)
    before = (world.state_hash(), world.time, world.frame, world.rng.bit_generator.state["state"]["state"])
    try:
        world.load(path)
    except EngineError:
        after = (world.state_hash(), world.time, world.frame, world.rng.bit_generator.state["state"]["state"])
        assert after == before, "a refused snapshot changes nothing"
    else:
        assert np.isfinite(world.agents["position"]).all() and (world.agents["goal"] <= 3).all()
    world.step(0.1)
    world.close()


# -- TOML configs -----------------------------------------------------------------------------------------------
VALUES = st.one_of(st.integers(-10**12, 10**12), st.floats(allow_nan=True, allow_infinity=True), st.booleans(),
                   st.text(max_size=12), st.lists(st.integers(), max_size=3), st.lists(st.text(max_size=5), max_size=3),
                   st.dictionaries(st.text(max_size=4), st.integers(), max_size=2))


def toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return {np.inf: "inf", -np.inf: "-inf"}.get(value, "nan" if value != value else repr(value))
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(v)}" for k, v in value.items()) + "}"
    return str(value)


@FUZZ
@given(entries=st.dictionaries(st.sampled_from([o.name for o in OPTIONS] + ["agnets", "x-y"]), VALUES, max_size=4),
       noise=st.binary(max_size=8))
def test_toml_configs_are_accepted_or_refused_by_the_options_table(tmp_path_factory, entries, noise):
    path = tmp_path_factory.mktemp("toml") / "scene.toml"
    text = "\n".join(f"{json.dumps(k)} = {toml_value(v)}" for k, v in entries.items()).encode() + b"\n" + noise
    path.write_bytes(text)
    try:
        config = read_config(path)
    except EngineError as exc:
        assert str(path) in str(exc)
        return
    options = {o.name: o for o in OPTIONS}
    for key, value in config.items():
        assert options[key].check(value, "again") == value


# -- GeoJSON ---------------------------------------------------------------------------------------------------------
COORD = st.floats(-1e7, 1e7, allow_nan=False)
PROPERTY = st.one_of(st.none(), st.integers(-5, 10**6), st.floats(allow_nan=True), st.text(max_size=8),
                     st.sampled_from(["12 m", "40 ft", "3", "1e3", "  7.5m ", "-2", "0", "nan", "inf m"]))


@FUZZ
@given(features=st.lists(st.fixed_dictionaries({
    "ring": st.lists(st.tuples(COORD, COORD), min_size=0, max_size=6),
    "height": PROPERTY, "levels": PROPERTY, "kind": st.sampled_from(["Polygon", "MultiPolygon", "Point", None])}),
    min_size=0, max_size=4))
def test_geojson_features_load_or_are_refused_naming_the_feature(tmp_path_factory, features):
    out = []
    for f in features:
        props = {k: v for k, v in (("height", f["height"]), ("building:levels", f["levels"])) if v is not None}
        ring = [list(p) for p in f["ring"]]
        coords = [[ring]] if f["kind"] == "MultiPolygon" else [ring]
        out.append({"type": "Feature", "properties": props, "geometry": {"type": f["kind"], "coordinates": coords}})
    path = tmp_path_factory.mktemp("geo") / "city.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "features": out}))
    try:
        city = load_city(path)
    except EngineError:
        return
    assert all(np.isfinite(r).all() for r in city.footprints) and (city.heights > 0).all()


# -- keyframe folders ------------------------------------------------------------------------------------------
@FUZZ
@given(lines=st.lists(st.one_of(
    st.sampled_from(["v 0 0 0", "v 1 0 0", "v 0 1 0", "v 0 0 1", "f 1 2 3", "f 1 3 4", "f 2 3 4", "v nan 0 0",
                     "v 1e39 0 0", "f 1 2 99", "f 0 1 2", "vt 0.5 0.5", "mtllib missing.mtl", "usemtl x", "g part",
                     "o thing", "vn 0 1 0", "f 1/1 2/1 3/1", "garbage", "v 1 2"]),
    st.text(max_size=10)), max_size=12), frames=st.integers(1, 3))
def test_keyframe_folders_load_or_are_refused(tmp_path_factory, lines, frames):
    folder = tmp_path_factory.mktemp("chars")
    for k in range(frames):
        (folder / f"f{k}.obj").write_text("\n".join(lines) + "\n")
    try:
        with _quiet():
            model = load_character(folder)
    except EngineError:
        return
    assert np.isfinite(model.vertices).all() and model.vertices[..., 1].min() == pytest.approx(0.0, abs=1e-5)


class _quiet:
    """Asset warnings are expected on garbage input; the test is about exceptions."""

    def __enter__(self):
        import warnings

        self._catch = warnings.catch_warnings()
        self._catch.__enter__()
        warnings.simplefilter("ignore")

    def __exit__(self, *exc):
        return self._catch.__exit__(*exc)


def test_a_mesh_file_that_is_not_a_mesh_is_refused(tmp_path):
    (tmp_path / "k.glb").write_bytes(b"glTF\x02\x00\x00\x00garbage")
    with pytest.raises(EngineError, match="cannot read mesh"):
        load_character(tmp_path)
    trimesh.creation.box().export(tmp_path / "k.glb")


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # numpy's .npy header parser meets a flipped escape
def test_single_byte_flips_across_the_whole_file_give_database_errors_only(database_bytes, tmp_path):
    """Every 9th byte of a small database flipped in turn (the sweep that once found raw zlib errors)."""
    path = tmp_path / "db.npz"
    outcomes = {"refused": 0, "loaded": 0}
    for offset in range(0, len(database_bytes), 9):
        raw = bytearray(database_bytes)
        raw[offset] ^= 0xFF
        path.write_bytes(bytes(raw))
        try:
            ImpostorDatabase.load(path)
            outcomes["loaded"] += 1  # a flip in zip padding or a comment field changes nothing checked
        except DatabaseError:
            outcomes["refused"] += 1
    assert outcomes["refused"] > 0.9 * sum(outcomes.values()), outcomes
