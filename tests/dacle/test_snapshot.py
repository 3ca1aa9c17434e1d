"""DACLE's snapshot: versioned plain data (dacle/snapshot.py), version-1 pickles still restore,
and nothing in a state folder can make DACLE run code."""

from __future__ import annotations

import os
import pickle
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

from comets_core import keys
from dacle import snapshot as snap
from dacle.core import DacleCore, SeenIds
from dacle.durable import DurableCore
from dacle.journal import LEGACY_SNAPSHOT, SNAPSHOT
from dacle.scenario import section5_story, story_records


@pytest.fixture(scope="module")
def story():
    s = section5_story(0)
    return s, story_records(s)


@pytest.fixture(scope="module")
def uninterrupted(story):
    s, recs = story
    reference = DacleCore(dem=s.dem)
    return reference, _run(reference, recs)


def _outputs(outs) -> list[bytes]:
    """Outputs as comparable bytes (numpy arrays included)."""
    return [snap.dumps(snap.encode((o.key, o.value, o.channel))) for o in outs]


def _feed(core: DacleCore, recs) -> list[bytes]:
    out = []
    for r in recs:
        out += _outputs(core.process(r))
    return out


def _run(core: DacleCore, recs) -> list[bytes]:
    return _feed(core, recs) + _outputs(core.flush())


def test_restored_core_continues_exactly_like_the_original(story) -> None:
    s, recs = story
    core = DacleCore(dem=s.dem)
    _feed(core, recs[:600])  # mid-story: tracks, looks, the grid, a reorder window in use
    assert core._heap and core.tracker.tracks
    data = snap.dumps(snap.snapshot_document(core, segment=3, published=core.n_events))
    assert not snap.is_legacy_pickle(data)
    doc = snap.loads(data)
    assert doc["format"] == snap.FORMAT and doc["format_version"] == snap.FORMAT_VERSION == 4
    restored, segment, published = snap.restore_core(doc)
    assert (segment, published) == (3, core.n_events)
    assert restored.seen._slots == core.seen._slots and len(restored.seen) == len(core.seen)
    assert all(r.id in restored.seen for r in recs[:600] if r.seq >= 0)  # replayed: duplicates
    assert _run(restored, recs[600:]) == _run(core, recs[600:])


def test_a_version_2_document_restores_without_measured_extents(story) -> None:
    s, recs = story
    core = DacleCore(dem=s.dem)
    _feed(core, recs[:1260])  # into the camera part of the story
    assert core.tracker._extent  # its camera measures gave their track an extent
    doc = snap.loads(snap.dumps(snap.snapshot_document(core, segment=1, published=0)))
    tracker = dict(doc["tracker"])
    del tracker["_extent"]  # what a version-2 DACLE wrote
    restored, _, _ = snap.restore_core({**doc, "tracker": tracker, "format_version": 2})
    assert restored.tracker._extent == {}
    assert [a.id for a in restored.tracker.alarms()] == [a.id for a in core.tracker.alarms()]
    _run(restored, recs[1260:])  # and it goes on, measuring extents again
    assert restored.tracker._extent


def test_a_version_3_document_restores_and_learns_the_cameras_again(story) -> None:
    s, recs = story
    core = DacleCore(dem=s.dem)
    _feed(core, recs[:1260])
    assert core.tracker._cameras  # the cameras that processed frames, per vehicle
    doc = snap.loads(snap.dumps(snap.snapshot_document(core, segment=1, published=0)))
    tracker = dict(doc["tracker"])
    del tracker["_cameras"]  # what a version-3 DACLE wrote
    restored, _, _ = snap.restore_core({**doc, "tracker": tracker, "format_version": 3})
    assert restored.tracker._cameras == {}
    _run(restored, recs[1260:])
    assert restored.tracker._cameras.keys() == core.tracker._cameras.keys()


def _frame(payload: bytes) -> bytes:
    return struct.pack(">II", len(payload), zlib.crc32(payload)) + payload


def _events(outs: list[bytes]) -> list[bytes]:
    return [o for o in outs if keys.DACLE_EVENTS.encode() in o[:40]]


def _state(core: DacleCore) -> bytes:
    alarms = [(a.id, a.status, a.p, a.position, a.cov) for a in core.tracker.alarms()]
    return snap.dumps(snap.encode((alarms, core.grid.p, core.n_events, core.counts)))


def test_a_version_1_state_folder_still_restores(tmp_path, story, uninterrupted) -> None:
    """Written the way the previous format did: pickle of the core + pickled journal frames."""
    s, recs = story
    reference, expected = uninterrupted

    core = DacleCore(dem=s.dem)
    head = _feed(core, recs[:500])
    v1 = {"core": core, "segment": 1, "published": core.n_events}
    (tmp_path / LEGACY_SNAPSHOT).write_bytes(pickle.dumps(v1, protocol=pickle.HIGHEST_PROTOCOL))
    with open(tmp_path / "journal.1.log", "wb") as fh:  # 100 more inputs journaled after it
        for r in recs[500:600]:
            fh.write(_frame(pickle.dumps(("in", r, None), protocol=pickle.HIGHEST_PROTOCOL)))
            head += _feed(core, [r])  # what the old DACLE published before it stopped
            marker = ("pub", core.n_events)
            fh.write(_frame(pickle.dumps(marker, protocol=pickle.HIGHEST_PROTOCOL)))

    durable, pending = DurableCore.open(tmp_path, dem=s.dem, fsync=False)
    tail = _outputs(pending)  # the restart republishes the alarms' and the grid's slots
    for r in recs[600:]:
        tail += _outputs(durable.handle(r))
    tail += _outputs(durable.flush())
    assert _events(head + tail) == _events(expected)  # every event once, in order
    assert _state(durable.core) == _state(reference)
    durable.snapshot()  # the next snapshot is version 2 and replaces the pickle
    assert (tmp_path / SNAPSHOT).exists() and not (tmp_path / LEGACY_SNAPSHOT).exists()
    durable.close()
    again, _ = DurableCore.open(tmp_path, dem=s.dem, fsync=False)
    assert _state(again.core) == _state(reference)


class _Exploit:
    """Unpickling this would create ``marker``: the test checks that it never exists."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_a_pickle_that_names_code_is_refused_not_run(tmp_path) -> None:
    (tmp_path / LEGACY_SNAPSHOT).write_bytes(
        pickle.dumps({"core": _Exploit(tmp_path / "pwned"), "segment": 0, "published": 0})
    )
    with pytest.raises(snap.SnapshotError, match="refused"):
        DurableCore.open(tmp_path, fsync=False)
    assert not (tmp_path / "pwned").exists()


def test_corrupt_or_foreign_snapshots_are_one_clear_error(tmp_path) -> None:
    with pytest.raises(snap.SnapshotError, match="msgpack"):
        snap.loads(b"\xc1garbage")
    with pytest.raises(snap.SnapshotError, match="not a DACLE snapshot"):
        snap.restore_core({"format": "other"})
    with pytest.raises(snap.SnapshotError, match="format version 99"):
        snap.restore_core({"format": snap.FORMAT, "format_version": 99})
    with pytest.raises(snap.SnapshotError, match="unknown record type"):
        snap.decode({"$rec": "Popen", "f": {}})
    with pytest.raises(snap.SnapshotError, match="fields"):
        snap.decode({"$rec": "GridComponent", "f": {"grid_id": 1}})


def test_every_attribute_is_snapshotted_or_rebuilt(story) -> None:
    """A new attribute of the core must be added to the snapshot format (or marked derived)."""
    s, recs = story
    core = DacleCore(dem=s.dem)
    _feed(core, recs[:50])
    for obj, state, derived in (
        (core, snap.CORE_STATE, snap.CORE_DERIVED),
        (core.grid, snap.GRID_STATE, snap.GRID_DERIVED),
        (core.tracker, snap.TRACKER_STATE, snap.TRACKER_DERIVED),
        (core.seen, snap.SEEN_STATE, ()),
    ):
        unclassified = set(vars(obj)) - set(state) - set(derived)
        assert not unclassified, f"{type(obj).__name__}: {sorted(unclassified)}"


def test_values_round_trip_with_their_types() -> None:
    seen = SeenIds()
    seen.add(("k", "w", 0, 5))
    value = {
        ("a", 1): [np.arange(3, dtype=np.float32), {1, 2}, (1.5, None)],
        "b": np.eye(2) > 0,
        "inf": float("-inf"),
    }
    back = snap.decode(snap.loads(snap.dumps(snap.encode(value))))
    assert back.keys() == value.keys()
    arr, s, t = back[("a", 1)]
    assert arr.dtype == np.float32 and np.array_equal(arr, np.arange(3))
    assert s == {1, 2} and t == (1.5, None) and back["b"].dtype == bool
    with pytest.raises(snap.SnapshotError, match="not part of"):
        snap.encode(seen)


def test_a_version_1_pickle_of_classes_that_moved_still_restores() -> None:
    """Look, Track and GridComponent lived in dacle.tracker when version 1 was written: the
    legacy reader resolves those names to their module now."""
    import io

    from dacle import track

    reader = snap._StateUnpickler(io.BytesIO(b""))
    for name in ("Look", "Track", "GridComponent"):
        assert reader.find_class("dacle.tracker", name) is getattr(track, name)
    with pytest.raises(snap.SnapshotError, match="refused"):
        reader.find_class("dacle.tracker", "inv3")
