"""#13 attacks by a raw zenoh client without credentials, refused and counted (default profile).

Each test plays an attack of the issue with a plain zenoh session on the mesh (the ``raw``
fixture) and checks that the reader refuses it, counts it, and that the real writer keeps its
slot.
"""

from __future__ import annotations

import secrets
import time
import tracemalloc

import msgpack
import pytest
import zenoh

from blackboard.codec import Limits, RecordError, decode_sample
from blackboard.errors import BlackboardError
from blackboard.keys import INFRA

from .helpers import raw_record, wait_for


def _rejected(bb, reason, n=1):
    return wait_for(lambda: bb.stats()["rejected"].get(reason, 0) >= n)


def _forged(bb, value, **kw):
    """A record that names ``bb`` as its writer, with its incarnation and born."""
    args = dict(writer=bb.node, incarnation=bb._incarnation, born=bb._born)
    args.update(kw)
    return raw_record(value, **args)


def test_records_forged_under_a_live_writers_name_are_impersonation(mesh, raw):
    dacle, cc = mesh.node("dacle"), mesh.node("cc")
    cc.watch("dacle/**", lambda r: None)
    time.sleep(0.1)
    dacle.write("dacle/alarms/1", {"status": "discarded"})
    assert wait_for(lambda: cc.read("dacle/alarms/1"))
    # the attack: overwrite the real alarm as `dacle`, and make up a new one
    raw.put(f"{cc.prefix}dacle/alarms/1", _forged(dacle, {"status": "confirmed"}, seq=50))
    raw.put(f"{cc.prefix}dacle/alarms/99", _forged(dacle, {"status": "confirmed"}, seq=1))
    assert _rejected(cc, "impersonation", 2)
    assert cc.read("dacle/alarms/1").value == {"status": "discarded"}
    assert cc.read("dacle/alarms/99") is None
    assert dacle.write("dacle/alarms/1", {"status": "tentative"}) == 2
    assert wait_for(lambda: cc.read("dacle/alarms/1").seq == 2)


def test_a_forged_newer_incarnation_is_refused_while_the_writer_lives(mesh, raw):
    dacle, cc = mesh.node("dacle"), mesh.node("cc")
    cc.watch("dacle/events", lambda r: None)
    time.sleep(0.1)
    dacle.write("dacle/events", "real-1")
    assert wait_for(lambda: cc.read("dacle/events"))
    forged = _forged(dacle, "forged", incarnation=secrets.randbits(63), born=time.time(), seq=1)
    raw.put(f"{cc.prefix}dacle/events", forged)
    assert _rejected(cc, "impersonation")
    dacle.write("dacle/events", "real-2")  # not refused as a replay of the forged incarnation
    assert wait_for(lambda: cc.read("dacle/events").value == "real-2")
    assert "replay" not in cc.stats()["rejected"] and cc.stats()["restarts"] == 0
    # a real restart, once the old incarnation has left, is accepted
    dacle.close()
    mesh.nodes.pop("dacle")
    assert wait_for(lambda: "dacle" not in cc.nodes())
    again = mesh.node("dacle")
    again.write("dacle/events", "restarted")
    assert wait_for(lambda: cc.read("dacle/events").value == "restarted")
    assert cc.stats()["restarts"] == 1


@pytest.mark.parametrize(
    "kw, what",
    [
        (dict(writer="a/b"), "writer with a /"),
        (dict(writer="x y"), "writer with a space"),
        (dict(incarnation=-1), "negative incarnation"),
        (dict(incarnation=2**64 - 1), "incarnation beyond uint63"),
        (dict(seq=2**64 - 1), "seq beyond uint63"),
        (dict(timestamp=0.0), "timestamp 0"),
        (dict(timestamp=-1.0), "negative timestamp"),
        (dict(born=-5.0), "negative born"),
    ],
)
def test_insane_envelopes_are_refused(mesh, raw, kw, what):
    b = mesh.node("b")
    b.watch("e", lambda r: None)
    time.sleep(0.1)
    raw.put(f"{b.prefix}e", raw_record(1, **kw))
    assert _rejected(b, "envelope"), what
    assert b.read("e") is None


def test_born_in_the_future_is_refused_like_a_timestamp(mesh, raw):
    b = mesh.node("b")
    b.watch("f", lambda r: None)
    time.sleep(0.1)
    raw.put(f"{b.prefix}f", raw_record(1, born=time.time() + 3600))
    assert _rejected(b, "future_timestamp")
    raw.put(f"{b.prefix}f", raw_record(2, timestamp=time.time() + 3600))  # no IndexError either
    assert _rejected(b, "future_timestamp", 2)
    assert b.read("f") is None and b.stats()["rejected_total"] == 2


def test_a_squatted_claim_cannot_take_a_live_writers_slot(mesh, raw):
    a, b = mesh.node("a"), mesh.node("b")
    b.watch("dacle/alarms/*", lambda r: None)
    time.sleep(0.1)
    a.write("dacle/alarms/1", "real")
    assert wait_for(lambda: b.read("dacle/alarms/1"))
    live = raw.liveliness()
    # the squatter even announces itself as a node: its claim time (1 ns) is still implausible
    tokens = [
        live.declare_token(f"{a.prefix}{INFRA}/node/squatter"),
        live.declare_token(f"{a.prefix}{INFRA}/claim/squatter/1/dacle/alarms/1"),
        live.declare_token(f"{a.prefix}{INFRA}/claim/ghost/1/dacle/alarms/2"),  # not alive
    ]
    assert wait_for(lambda: "squatter" in b.nodes())
    time.sleep(0.2)
    raw.put(f"{b.prefix}dacle/alarms/1", raw_record("squatted", writer="squatter"))
    assert _rejected(b, "second_writer")
    assert a.write("dacle/alarms/1", "still mine") == 2  # a did not lose its claim
    assert wait_for(lambda: b.read("dacle/alarms/1").value == "still mine")
    assert b.write("dacle/alarms/2", "free") == 1  # a dead node's token claims nothing
    for t in tokens:
        t.undeclare()


def test_a_two_million_entry_batch_is_refused_before_it_is_built(mesh, raw):
    entry = b"\x93\x01\xcb" + msgpack.packb(time.time())[1:] + b"\xc0"  # [1, t, nil]
    n = 2_000_000
    header = msgpack.packb([1, "flood", 7, time.time() - 10, 0])[1:]  # the 5 header fields
    batch = b"\x96" + header + b"\xdd" + n.to_bytes(4, "big") + entry * n
    assert len(batch) < Limits().max_record_bytes  # within the record size limit
    tracemalloc.start()
    try:
        with pytest.raises(RecordError, match="batch of 2000000 entries") as err:
            decode_sample(batch)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert err.value.reason == "too_large"
    assert peak < 2 * len(batch) and peak < 1 << 20  # the header was read, nothing built
    b = mesh.node("b")
    b.watch("flood", lambda r: None)
    time.sleep(0.1)
    raw.put(f"{b.prefix}flood", batch, congestion_control=zenoh.CongestionControl.BLOCK)
    assert _rejected(b, "too_large")


def test_an_authenticate_hook_binds_writers_to_authenticated_sessions(mesh, raw):
    a = mesh.node("a")
    a_zid = str(a.session.zid())
    reader = mesh.node("reader", authenticate={a_zid: "a"}.get)
    reader.watch("h/*", lambda r: None)
    time.sleep(0.1)
    a.write("h/1", 1)
    assert wait_for(lambda: reader.read("h/1"))
    raw.put(f"{reader.prefix}h/2", raw_record(2, writer="ghost"))  # not authenticated
    assert _rejected(reader, "impersonation")
    assert reader.read("h/2") is None and reader.read("h/1").value == 1


def test_a_key_writers_hook_binds_keys_to_their_writers(mesh, raw):
    # the secure profile's access control lets only "dacle" put on alarms/*: a record there
    # naming anyone else is forged, whatever session its timestamp names
    allowed = {"alarms": frozenset({"dacle"})}
    reader = mesh.node("reader", key_writers=lambda key: allowed.get(key.split("/")[0]))
    reader.watch("**", lambda r: None)
    dacle = mesh.node("dacle")
    time.sleep(0.1)
    dacle.write("alarms/1", "confirmed")
    assert wait_for(lambda: reader.read("alarms/1"))
    raw.put(f"{reader.prefix}alarms/2", raw_record("confirmed", writer="mallory"))
    assert _rejected(reader, "impersonation")
    assert reader.read("alarms/2") is None
    raw.put(f"{reader.prefix}free/1", raw_record(1, writer="mallory"))  # no rule for this key
    assert wait_for(lambda: reader.read("free/1"))
    assert reader.read("alarms/1").writer == "dacle"


def test_deletes_are_the_writers_and_reach_replicas_late_joiners_and_queries(mesh, raw):
    a, b = mesh.node("a"), mesh.node("b")
    b.watch("d/*", lambda r: None)
    time.sleep(0.1)
    a.write("d/1", "confirmed")
    a.write("d/2", "kept")
    assert wait_for(lambda: b.read("d/1") and b.read("d/2"))
    # the attack: a plain zenoh delete of a live slot, and one naming the writer
    raw.delete(f"{b.prefix}d/2")
    assert _rejected(b, "delete")
    raw.delete(f"{b.prefix}d/2", attachment=_forged(a, None, seq=99)[:-1] + b"\xc7\x00\x02")
    assert _rejected(b, "impersonation")
    raw.delete(f"{b.prefix}d/2", attachment=raw_record(None, writer="other")[:-1] + b"\xc7\x00\x02")
    assert _rejected(b, "delete", 2)  # a well-formed deletion by someone who is not the writer
    assert b.read("d/2").value == "kept"
    # the writer's own delete reaches the replica, a late joiner and a query
    assert a.delete("d/1") == 2
    assert a.read("d/1") is None
    assert wait_for(lambda: b.read("d/1") is None)
    late = mesh.node("late")
    late.replicate("d/*")
    assert wait_for(lambda: late.read("d/2") is not None)
    assert late.read("d/1") is None
    assert [r.key for r in b.query("d/*")] == ["d/2"]
    # an old record of the slot arriving late does not bring it back; a new write does
    raw.put(f"{b.prefix}d/1", _forged(a, "stale", seq=1))
    assert a.write("d/1", "again") == 3
    assert wait_for(lambda: b.read("d/1") is not None and b.read("d/1").value == "again")
    with pytest.raises(BlackboardError):
        b.delete("d/2")  # b does not write it


def test_per_slot_state_is_bounded_and_slots_nobody_writes_are_forgotten(mesh, raw, monkeypatch):
    from blackboard import receive

    monkeypatch.setattr(receive, "SWEEP_PERIOD", 0.2)
    a = mesh.node("a")
    b = mesh.node("b", limits=Limits(max_slots=300, forget_after=1.0))
    b.watch("fl/**", lambda r: None, maxsize=1024)  # a ring that holds the whole flood
    time.sleep(0.1)
    block = zenoh.CongestionControl.BLOCK
    for i in range(400):  # a flood of distinct keys from a writer that is no live node
        record = raw_record(i, writer="flood", timestamp=time.time())
        raw.put(f"{b.prefix}fl/{i}", record, congestion_control=block)
    assert _rejected(b, "too_many_slots", 100)
    assert b.stats()["slots"] == 300
    a.write("fl/live", "a live writer is never refused")
    assert wait_for(lambda: b.read("fl/live") is not None)
    time.sleep(1.5)
    raw.put(f"{b.prefix}fl/late", raw_record("wakes the sweep", writer="flood"))
    assert wait_for(lambda: b.stats()["slots"] <= 2)  # a's slot (and the late one)
    assert b.read("fl/live").value == "a live writer is never refused"
    assert b.read("fl/7") is None
