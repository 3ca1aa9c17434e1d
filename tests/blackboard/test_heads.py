"""Heads (blackboard.heads): the last record of a burst that never reached a reader -- no later
record shows the gap -- is caught up on once its writer announces the slot's head."""

from __future__ import annotations

import time
from collections import deque

from blackboard import Channel
from blackboard.heads import ANNOUNCE_AFTER_S, HeadsAnnouncer, encode_heads, heads_key
from blackboard.record import Record
from blackboard.repair import LATE_JOIN_RECORDS
from tests.blackboard.helpers import wait_for
from tests.blackboard.test_repair import _lossy


def test_the_lost_last_record_of_a_burst_is_caught_up_on(mesh) -> None:
    a, b = mesh.node("a"), mesh.node("b")
    got: list[int] = []
    b.watch("uav/x/task", lambda r: got.append(r.value))
    assert wait_for(lambda: "a" in b.nodes())
    a.write("uav/x/task", 0)
    assert wait_for(lambda: got == [0])
    _lossy(a, "uav/x/task", {2})  # the burst's last record never leaves a
    a.write("uav/x/task", 1)
    time.sleep(0.01)
    a.write("uav/x/task", 2)
    assert wait_for(lambda: got == [0, 1])
    time.sleep(0.3)
    assert got == [0, 1]  # no later record: no gap to see
    assert wait_for(lambda: got == [0, 1, 2], timeout=ANNOUNCE_AFTER_S[0] + 5), got
    s = b.stats()
    assert s["catch_ups"] >= 1 and s["gaps"] == 0
    assert a.stats()["heads_sent"] >= 1


def test_a_slot_whose_only_record_was_lost_is_caught_up_on(mesh) -> None:
    a, b = mesh.node("a"), mesh.node("b")
    got: list[int] = []
    b.watch("uav/*/task", lambda r: got.append(r.value))
    assert wait_for(lambda: "a" in b.nodes())
    a.write("uav/y/task", 1)  # declares the slot, and is delivered
    assert wait_for(lambda: got == [1])
    _lossy(a, "uav/y/task", {1, 2})
    a.write("uav/y/task", 2)
    time.sleep(0.01)
    a.write("uav/y/task", 3)
    assert wait_for(lambda: got == [1, 2, 3], timeout=ANNOUNCE_AFTER_S[0] + 5), got


def test_heads_of_a_steady_writer_are_not_announced() -> None:
    """A slot written steadily announces nothing (each record shows the gap before it); once
    it is quiet, its head goes out at each of the quiet times, then never again."""
    slot = type("S", (), {})()
    slot.key, slot.channel = "k", Channel.CONTROL
    slot.history = deque([Record("k", 0, "a", 1, 0.0, Channel.CONTROL, 1, 0.0)])
    ann = HeadsAnnouncer.__new__(HeadsAnnouncer)
    ann._slots, ann._seen = {"k": slot}, {}
    told = []
    for step in range(40):  # 10 s in steps of 0.25 s; a write every 0.5 s for the first 3 s
        now = step * 0.25
        if now < 3.0 and step % 2 == 0:
            seq = slot.history[-1].seq + 1
            slot.history.append(Record("k", 0, "a", seq, now, Channel.CONTROL, 1, 0.0))
        told += [(now, h) for h in ann.due(now)]
    last_write = 2.5
    assert [t for t, _ in told] == [last_write + q for q in ANNOUNCE_AFTER_S]
    assert all(h == ("k", slot.history[-1].seq) for _, h in told)


def test_forged_and_malformed_heads_are_refused(mesh, raw) -> None:
    a, b = mesh.node("a"), mesh.node("b")
    got: list[int] = []
    b.watch("k", lambda r: got.append(r.value))
    a.write("k", 1)
    assert wait_for(lambda: got == [1] and "a" in b.nodes())
    inc, born = a._incarnation, a._born  # what a forger could read from a's records
    raw.put(heads_key(b.prefix, "a"), encode_heads("a", inc, born, [("k", 9)]))
    raw.put(heads_key(b.prefix, "a"), b"\x93not heads")
    assert wait_for(lambda: b.stats()["rejected"].get("malformed", 0) >= 1)
    assert wait_for(lambda: b.stats()["rejected"].get("impersonation", 0) >= 1)
    assert b.stats()["catch_ups"] == 0 and got == [1]


def test_a_watch_whose_first_record_follows_a_lost_one_gets_it(mesh) -> None:
    """The first record a watch sees of a CONTROL slot brings the ones just before it (what
    Zenoh's late-joiner history asks for, and missed once when a node started while its
    slot's writer wrote)."""
    a, b = mesh.node("a"), mesh.node("b")
    got: list[int] = []
    b.watch("uav/z/task", lambda r: got.append(r.value))
    a.claim("uav/z/task")
    assert wait_for(lambda: "a" in b.nodes())
    _lossy(a, "uav/z/task", {1})
    a.write("uav/z/task", 1)  # lost
    time.sleep(0.01)
    a.write("uav/z/task", 2)
    assert wait_for(lambda: got == [1, 2]), got
    assert b.stats()["repaired"] == 1


def test_a_late_watch_gets_no_more_than_the_late_joiner_history(mesh) -> None:
    """A watch that starts after 100 records gets the last 64 (Zenoh's late-joiner history),
    and asking for the ones before its first brings none of the older ones."""
    a, b = mesh.node("a"), mesh.node("b")
    for i in range(1, 101):
        a.write("k", i)
        time.sleep(0.005)  # one sample each (Zenoh's cache counts samples, a batch is one)
    got: list[int] = []
    b.watch("k", lambda r: got.append(r.value))
    assert wait_for(lambda: got and got[-1] == 100), got
    time.sleep(0.3)
    assert got == list(range(101 - LATE_JOIN_RECORDS, 101)), got
