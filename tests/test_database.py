"""Impostor database files, the bake cache and the bake CLI."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

from engine import InvalidValueError
from engine.bake.__main__ import main as bake_main
from engine.character.model import CharacterModel
from engine.character.procedural import WalkerSpec, make_walker
from engine.impostor import cache
from engine.impostor.baker import BakeParams, bake
from engine.impostor.database import RECORD_ARRAYS, DatabaseError, ImpostorDatabase
from engine.impostor.layouts import LatLongLayout, OctahedralLayout


@pytest.fixture(scope="module")
def small():
    return make_walker(WalkerSpec(detail=8, keyframes=4))


@pytest.fixture(scope="module")
def db(small):
    return bake(small, OctahedralLayout(4), BakeParams(image_size=32), progress=False)


def test_round_trip_is_exact(db, tmp_path):
    path = tmp_path / "w.npz"
    db.save(path)
    loaded = ImpostorDatabase.load(path)
    for name in RECORD_ARRAYS:
        np.testing.assert_array_equal(getattr(loaded, name), getattr(db, name))
    for a, b in zip(loaded.albedo_pages + loaded.normal_pages, db.albedo_pages + db.normal_pages):
        np.testing.assert_array_equal(a, b)
    assert loaded.layout == db.layout and loaded.params == db.params
    assert loaded.tight_bytes == db.tight_bytes and loaded.info["stored"] == db.info["stored"]


def test_truncated_file_is_rejected(db, tmp_path):
    path = tmp_path / "w.npz"
    db.save(path)
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(DatabaseError, match="truncated"):
        ImpostorDatabase.load(path)


def saved_and_edited(db, path, edit):
    """Save ``db`` to ``path``, then rewrite it as a consistent zip with ``edit(arrays)`` applied."""
    db.save(path)
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    edit(arrays)
    np.savez_compressed(path, **arrays)
    return path


def test_corrupt_array_is_caught_by_its_checksum(db, tmp_path):
    path = saved_and_edited(db, tmp_path / "w.npz", lambda a: a.update(corners=a["corners"] + 1e-3))
    with pytest.raises(DatabaseError, match="checksum of 'corners'"):
        ImpostorDatabase.load(path)


def test_wrong_version_and_foreign_files_are_rejected(db, tmp_path):
    def bump_version(arrays):
        header = json.loads(bytes(arrays["header"]).decode())
        header["version"] = 999
        arrays["header"] = np.frombuffer(json.dumps(header).encode(), np.uint8)

    path = saved_and_edited(db, tmp_path / "w.npz", bump_version)
    with pytest.raises(DatabaseError, match="version 999"):
        ImpostorDatabase.load(path)
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(DatabaseError, match="no readable header"):
        ImpostorDatabase.load(tmp_path / "other.npz")
    with pytest.raises(DatabaseError, match="does not exist"):
        ImpostorDatabase.load(tmp_path / "missing.npz")
    with zipfile.ZipFile(tmp_path / "empty.npz", "w"):
        pass
    with pytest.raises(DatabaseError, match="header"):
        ImpostorDatabase.load(tmp_path / "empty.npz")


def test_failed_write_keeps_the_old_file(db, tmp_path, monkeypatch):
    path = tmp_path / "w.npz"
    db.save(path)
    before = path.read_bytes()

    def fail(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("engine.atomic.os.fsync", fail)
    with pytest.raises(OSError):
        db.save(path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w.npz"]


def test_memory_figures(db):
    assert db.grid_bytes == db.count * 32 * 32 * 8
    assert 0 < db.tight_bytes < db.grid_bytes
    assert db.info["tight_bytes"] == db.tight_bytes


def test_cache_bakes_once_and_recovers_from_a_corrupt_file(small, tmp_path, monkeypatch):
    layout, params = LatLongLayout(8, 2), BakeParams(image_size=32)
    first = cache.cached_bake(small, layout, params, folder=tmp_path, progress=False)
    assert first.info["cache"]["hit"] is False
    calls = []
    real_bake = cache.bake
    monkeypatch.setattr(cache, "bake", lambda *a, **k: calls.append(1) or real_bake(*a, **k))
    second = cache.cached_bake(small, layout, params, folder=tmp_path, progress=False)
    assert second.info["cache"]["hit"] is True and calls == []
    np.testing.assert_array_equal(second.corners, first.corners)
    other = cache.cached_bake(small, layout, BakeParams(image_size=40), folder=tmp_path, progress=False)
    assert other.info["cache"]["hit"] is False and calls == [1], "other parameters, other key"
    path = tmp_path / first.info["cache"]["path"].split("/")[-1]
    path.write_bytes(b"garbage")
    again = cache.cached_bake(small, layout, params, folder=tmp_path, progress=False)
    assert again.info["cache"]["hit"] is False and calls == [1, 1]
    assert ImpostorDatabase.load(path).count == again.count


def test_bake_key_changes_with_content(small):
    layout, params = LatLongLayout(8, 2), BakeParams()
    moved = CharacterModel(small.vertices + np.float32(0.001), small.faces, small.albedo, small.region,
                           small.region_names, small.cycle_length, small.name)
    assert cache.bake_key(small, layout, params) != cache.bake_key(moved, layout, params)
    assert cache.bake_key(small, layout, params) == cache.bake_key(small, LatLongLayout(8, 2), BakeParams())


def test_degenerate_template_is_rejected():
    point = CharacterModel(np.zeros((1, 3, 3)), [[0, 1, 2]], np.ones((3, 3)), np.zeros(3), ("a",))
    with pytest.raises(InvalidValueError, match="no extent"):
        bake(point, LatLongLayout(8, 2), BakeParams(image_size=16), progress=False)


def test_cli_bakes_default_and_reports(tmp_path, capsys):
    out = tmp_path / "walker.npz"
    rc = bake_main(["default", "--out", str(out), "--keyframes", "2", "--azimuths", "8", "--elevations", "2",
                    "--size", "32", "--quiet"])
    assert rc == 0
    report = capsys.readouterr().out
    assert "samples 32" in report and "pages" in report and "MB" in report
    assert ImpostorDatabase.load(out).keyframes == 2


def test_cli_explains_bad_input(tmp_path, capsys):
    rc = bake_main([str(tmp_path / "nothing"), "--out", str(tmp_path / "x.npz"), "--quiet"])
    assert rc == 2 and "does not exist" in capsys.readouterr().err
    rc = bake_main(["default", "--out", str(tmp_path / "x.npz"), "--keyframes", "99", "--quiet"])
    assert rc == 2 and "99 keyframes" in capsys.readouterr().err
    assert not (tmp_path / "x.npz").exists()
