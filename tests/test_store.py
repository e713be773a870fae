"""Agent store: spawn/despawn invariants, id mapping, snapshots, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, invariant, rule

from components import HEADING, POSITION, Column
from engine import AgentStore, InvalidValueError, SnapshotError, SnapshotWarning, UnknownColumnError
from engine.testing import drop_snapshot_column

TAG = Column("tag", np.int64, (), -1, "test payload that follows its agent")


def make_store(capacity: int = 4) -> AgentStore:
    return AgentStore((POSITION, HEADING, TAG), capacity)


def test_spawn_fills_defaults_and_values():
    store = make_store()
    ids = store.spawn(3, heading=[0.5, 1.0, 1.5])
    assert ids.tolist() == [0, 1, 2]
    assert store.count == 3
    np.testing.assert_array_equal(store["heading"], np.float32([0.5, 1.0, 1.5]))
    np.testing.assert_array_equal(store["position"], np.zeros((3, 3), np.float32))
    assert store["tag"].tolist() == [-1, -1, -1]


def test_capacity_grows_in_spawn_and_keeps_values():
    store = make_store(capacity=2)
    store.spawn(2, tag=[7, 8])
    store.spawn(50, tag=9)
    assert store.capacity >= 52
    assert store["tag"][:3].tolist() == [7, 8, 9]


def test_despawn_swaps_last_into_hole_and_values_follow_ids():
    store = make_store()
    ids = store.spawn(5, tag=np.arange(5) * 10)
    store.despawn([ids[1]])
    assert store.count == 4
    assert sorted(store.ids.tolist()) == [0, 2, 3, 4]
    assert store["tag"][store.rows_of([4])].tolist() == [40]
    assert store.ids[1] == 4  # the last row moved into the hole


def test_despawn_accepts_a_view_of_the_store_ids():
    store = make_store()
    store.spawn(6, tag=np.arange(6))
    store.despawn(store.ids[:2])
    assert sorted(store.ids.tolist()) == [2, 3, 4, 5]
    assert store["tag"][store.rows_of([2, 3, 4, 5])].tolist() == [2, 3, 4, 5]


def test_permute_moves_rows_and_keeps_ids_with_values():
    store = make_store()
    position = np.arange(15, dtype=np.float32).reshape(5, 3)
    store.spawn(5, tag=np.arange(5) * 10, position=position)
    store.permute([4, 2, 0, 1, 3])
    assert store.ids.tolist() == [4, 2, 0, 1, 3]
    assert store["tag"].tolist() == [40, 20, 0, 10, 30]
    np.testing.assert_array_equal(store["position"], position[[4, 2, 0, 1, 3]])  # whole rows of a (n, 3) column
    assert store.rows_of([0, 4]).tolist() == [2, 0]
    with pytest.raises(InvalidValueError, match="permutation"):
        store.permute([0, 0, 1, 2, 3])


def test_despawn_rejects_dead_and_duplicate_ids_without_change():
    store = make_store()
    ids = store.spawn(3)
    store.despawn([ids[0]])
    before = store.state_hash()
    with pytest.raises(InvalidValueError, match="not alive"):
        store.despawn([ids[0]])
    with pytest.raises(InvalidValueError, match="duplicate"):
        store.despawn([ids[1], ids[1]])
    with pytest.raises(InvalidValueError, match="not alive"):
        store.despawn([99])
    assert store.state_hash() == before


def test_nan_position_rejected_and_store_unchanged():
    store = make_store()
    store.spawn(2)
    before, count = store.state_hash(), store.count
    bad = np.zeros((3, 3))
    bad[2, 1] = np.nan
    with pytest.raises(InvalidValueError, match=r"position.*agent 2.*non-finite"):
        store.spawn(3, position=bad)
    assert store.count == count and store.state_hash() == before


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"position": np.zeros((2, 2))}, "do not fit"),
        ({"tag": 1.5}, "non-integral"),
        ({"tag": np.inf}, "non-finite"),
        ({"heading": "north"}, "not numeric"),
    ],
)
def test_bad_values_name_the_column(kwargs, message):
    store = make_store()
    with pytest.raises(InvalidValueError, match=message):
        store.spawn(2, **kwargs)
    assert store.count == 0


def test_unknown_column_in_spawn_and_access():
    store = make_store()
    with pytest.raises(UnknownColumnError, match="velocity"):
        store.spawn(1, velocity=0.0)
    with pytest.raises(UnknownColumnError, match="velocity"):
        store.column("velocity")


@pytest.mark.parametrize("capacity", [-1, 2.5, True, "8"])
def test_bad_capacity_rejected(capacity):
    with pytest.raises(InvalidValueError, match="capacity"):
        AgentStore((POSITION,), capacity)


@pytest.mark.parametrize("n", [-1, 1.0, None])
def test_bad_spawn_count_rejected(n):
    with pytest.raises(InvalidValueError, match="spawn count"):
        make_store().spawn(n)


def test_spawn_zero_and_despawn_nothing_are_no_ops():
    store = make_store()
    assert store.spawn(0).size == 0
    store.despawn([])
    assert store.count == 0
    assert store["position"].shape == (0, 3)


def test_declare_conflicting_schema_and_after_freeze():
    store = make_store()
    with pytest.raises(InvalidValueError, match="already declared"):
        store.declare(Column("tag", np.float32))
    store.declare(TAG)  # identical redeclaration is fine
    store.freeze()
    with pytest.raises(InvalidValueError, match="after the world was finalised"):
        store.declare(Column("late", np.float32))


def test_column_schema_validation():
    with pytest.raises(ValueError, match="identifier"):
        Column("not a name", np.float32)
    with pytest.raises(ValueError, match="positive"):
        Column("v", np.float32, (0,))
    with pytest.raises(ValueError, match="not finite"):
        Column("v", np.float32, (), np.nan)
    with pytest.raises(ValueError, match="does not fit"):
        Column("v", np.float32, (3,), (1, 2))
    with pytest.raises(ValueError, match="dtype"):
        Column("v", np.complex64)


def test_snapshot_round_trip_is_exact(tmp_path):
    rng = np.random.default_rng(3)
    store = make_store()
    ids = store.spawn(20, position=rng.normal(size=(20, 3)) * 1e5, heading=rng.uniform(0, 6.3, 20), tag=np.arange(20))
    store.despawn(ids[[0, 5, 19]])
    path = tmp_path / "agents.npz"
    store.save(path)
    other = make_store()
    other.load(path)
    assert other.state_hash() == store.state_hash()
    assert other.spawn(1).tolist() == [20]  # ids continue, never reused
    assert other.rows_of(store.ids).tolist() == list(range(store.count))


def test_snapshot_schema_mismatch_and_corrupt_file(tmp_path):
    store = make_store()
    store.spawn(3)
    path = tmp_path / "agents.npz"
    store.save(path)
    with pytest.raises(SnapshotError, match="differ"):
        AgentStore((POSITION,)).load(path)
    path.write_bytes(path.read_bytes()[:40])
    target = refuses_unchanged(make_store(), path, "not a readable")
    with pytest.raises(SnapshotError, match="does not exist"):
        target.load(tmp_path / "missing.npz")


def refuses_unchanged(target: AgentStore, path, says: str) -> AgentStore:
    """``target`` with two agents refuses the snapshot at ``path`` (SnapshotError matching ``says``) and keeps
    its state; returns it."""
    target.spawn(2)
    before = target.state_hash()
    with pytest.raises(SnapshotError, match=says):
        target.load(path)
    assert target.state_hash() == before
    return target


def test_a_snapshot_saved_before_a_derived_column_existed_loads_it_from_its_source(tmp_path):
    """A column declared with derived_from that the snapshot lacks takes a copy of its source, with a
    SnapshotWarning naming both; without derived_from, or with a source stored in another dtype or shape or
    not stored at all, the snapshot is refused and the store keeps what it had."""
    aim = Column("aim", np.float32, (), 0.0, "test", derived_from="heading")
    store = AgentStore((POSITION, HEADING, TAG, aim))
    store.spawn(5, heading=np.linspace(0.0, 6.0, 5), aim=9.0)
    path = tmp_path / "old.npz"
    store.save(path)
    drop_snapshot_column(path, "aim")
    newer = AgentStore((POSITION, HEADING, TAG, aim))
    with pytest.warns(SnapshotWarning, match="no column 'aim'.*taken from 'heading'"):
        newer.load(path)
    np.testing.assert_array_equal(newer["aim"], newer["heading"])
    np.testing.assert_array_equal(newer["heading"], store["heading"])
    for schema in ((POSITION, HEADING, TAG, Column("aim", np.float32, (), 0.0)),  # not derived
                   (POSITION, HEADING, TAG, Column("aim", np.float32, (2,), 0.0, derived_from="heading")),
                   (POSITION, HEADING, TAG, Column("aim", np.float32, (), 0.0, derived_from="elsewhere"))):
        refuses_unchanged(AgentStore(schema), path, "differ")
    with pytest.raises(ValueError, match="derived_from 'aim' must name another column"):
        Column("aim", np.float32, derived_from="aim")


def test_failed_save_keeps_previous_file(tmp_path, monkeypatch):
    store = make_store()
    store.spawn(2, tag=[1, 2])
    path = tmp_path / "agents.npz"
    store.save(path)
    original = path.read_bytes()
    store.spawn(1, tag=3)

    def disk_full(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("engine.atomic.os.fsync", disk_full)
    with pytest.raises(OSError, match="No space"):
        store.save(path)
    assert path.read_bytes() == original
    assert [p.name for p in tmp_path.iterdir()] == ["agents.npz"]


class SpawnDespawnMachine(RuleBasedStateMachine):
    """Random spawn/despawn sequences against a dict model id -> tag."""

    def __init__(self) -> None:
        super().__init__()
        self.store = make_store(capacity=1)
        self.model: dict[int, int] = {}
        self.seen: set[int] = set()

    @rule(n=st.integers(0, 20), base=st.integers(-1000, 1000))
    def spawn(self, n, base):
        tags = base + np.arange(n)
        ids = self.store.spawn(n, tag=tags, position=np.c_[tags, tags, tags].astype(float))
        assert not (set(ids.tolist()) & self.seen), "ids must never be reused"
        self.seen.update(ids.tolist())
        self.model.update(zip(ids.tolist(), tags.tolist()))

    @rule(data=st.data())
    def despawn(self, data):
        if not self.model:
            return
        chosen = data.draw(st.lists(st.sampled_from(sorted(self.model)), unique=True, max_size=len(self.model)))
        self.store.despawn(chosen)
        for i in chosen:
            del self.model[i]

    @invariant()
    def rows_are_dense_and_values_follow_ids(self):
        store = self.store
        assert store.count == len(self.model)
        assert sorted(store.ids.tolist()) == sorted(self.model)
        ids = np.array(sorted(self.model), dtype=np.int64)
        rows = store.rows_of(ids)
        assert sorted(rows.tolist()) == list(range(store.count))
        assert store.ids_of(rows).tolist() == ids.tolist()
        expected = [self.model[i] for i in ids.tolist()]
        assert store["tag"][rows].tolist() == expected
        np.testing.assert_array_equal(store["position"][rows, 1], np.float32(expected))


SpawnDespawnMachine.TestCase.settings = settings(max_examples=60, stateful_step_count=30, deadline=None)
TestSpawnDespawn = SpawnDespawnMachine.TestCase
