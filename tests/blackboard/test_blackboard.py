"""Blackboard nodes in one process, around an in-process router (the mission's embedded mode)."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

# submodule imports: this test package is itself named ``blackboard`` on pytest's path
from blackboard.config import build_config
from blackboard.core import Blackboard, BlackboardError, SecondWriterError
from blackboard.qos import Channel
from blackboard.writer import NO_BATCHING

from .helpers import raw_record, wait_for


def test_write_read_watch(mesh):
    a, b = mesh.node("a"), mesh.node("b")
    got = []
    b.watch("x/*", got.append)
    seq = a.write("x/1", {"v": 1.0, "cov": np.eye(2)})
    assert seq == 1
    assert a.read("x/1").value["v"] == 1.0  # own writes are in the local replica at once
    assert a.write("x/1", {"v": 2.0}) == 2
    assert wait_for(lambda: len(got) == 2)
    assert [r.seq for r in got] == [1, 2]
    rec = b.read("x/1")
    assert rec.value == {"v": 2.0} and rec.writer == "a" and rec.seq == 2
    assert rec.channel is Channel.CONTROL and rec.age >= 0
    s = b.stats()
    assert s["received"]["control"] == 2 and s["rejected_total"] == 0
    assert a.stats()["sent"]["control"] == 2


def test_iterator_watch_and_close(mesh):
    a, b = mesh.node("a"), mesh.node("b")
    w = b.watch("uav/*/pose")
    time.sleep(0.05)
    a.write("uav/h/pose", {"x": 1}, channel=Channel.TELEMETRY)
    rec = w.get(timeout=3)
    assert rec is not None and rec.key == "uav/h/pose" and rec.channel is Channel.TELEMETRY
    threading.Timer(0.1, w.close).start()
    assert list(w) == []  # iteration ends when the watch closes
    with pytest.raises(BlackboardError):
        b.watch("x", lambda r: None).get()


def test_a_draining_close_delivers_what_had_arrived(mesh):
    a, b = mesh.node("a", batching=NO_BATCHING), mesh.node("b")
    got = {"drained": [], "cut": []}

    def slow(name):
        def callback(rec):
            time.sleep(0.02)  # e.g. DACLE fusing and journaling a record
            got[name].append(rec.value)

        return callback

    drained, cut = b.watch("d/k", slow("drained")), b.watch("d/k", slow("cut"))
    time.sleep(0.1)
    for i in range(40):
        a.write("d/k", i)
    assert wait_for(lambda: got["drained"] and got["cut"])
    cut.close()
    assert drained.drain(10.0)
    drained.close()
    assert got["drained"] == list(range(40))  # in order, none left in the ring
    assert len(got["cut"]) < 40  # a plain close drops what is still queued


def test_late_joiner_gets_current_values(mesh):
    a = mesh.node("a")
    for i in range(3):
        a.write(f"alarms/{i}", {"p": 0.1 * i})
    a.write("alarms/0", {"p": 0.9})
    late = mesh.node("late")
    got = {}
    late.watch("alarms/*", lambda r: got.__setitem__(r.key, r))
    assert wait_for(lambda: len(got) == 3)
    assert got["alarms/0"].value == {"p": 0.9} and got["alarms/0"].seq == 2
    # read() of an unwatched slot starts replicating it
    other = mesh.node("other")
    other.read("alarms/2")
    assert wait_for(lambda: other.read("alarms/2")) is not None
    assert other.read("alarms/2").value == {"p": 0.2}


def test_query(mesh):
    a, b = mesh.node("a"), mesh.node("b")
    a.write("d/1", 1)
    a.write("d/2", 2)
    recs = b.query("d/*", timeout=2)
    assert [(r.key, r.value) for r in recs] == [("d/1", 1), ("d/2", 2)]
    assert b.read("d/2").value == 2  # replies feed the replica


def test_second_writer_refused(mesh):
    a, b = mesh.node("a"), mesh.node("b")
    b.watch("slot", lambda r: None)
    a.write("slot", 1)
    # once b has heard of a's write (its claim travels ahead of the record on the same link),
    # b may not write the slot; the race before that is test_second_writer_detected_from_records
    assert wait_for(lambda: b.read("slot"))
    with pytest.raises(SecondWriterError, match="already written by node 'a'"):
        b.write("slot", 2)
    b.write("other", 1)  # other slots are fine
    a.close()
    assert wait_for(lambda: "a" not in b.nodes())
    b.write("slot", 3)  # the owner left: the slot can be taken over


def test_second_writer_detected_from_records(mesh, raw):
    a, b = mesh.node("a"), mesh.node("b")
    b.watch("s", lambda r: None)
    a.write("s", 1)
    assert wait_for(lambda: b.read("s"))
    # an intruder that never claims the slot: its records are refused by readers
    raw.put(f"{b.prefix}s", raw_record(666, writer="intruder"))
    assert wait_for(lambda: b.stats()["rejected"].get("second_writer"))
    assert b.read("s").value == 1 and b.read("s").writer == "a"


def test_nodes_join_leave(mesh):
    a = mesh.node("a")
    events = []
    a.on_nodes(lambda ev, n: events.append((ev, n)))
    assert ("join", "a") in events
    b = mesh.node("b")
    assert wait_for(lambda: ("join", "b") in events)
    assert a.nodes() == {"a", "b"}
    b.close()
    assert wait_for(lambda: ("leave", "b") in events)
    assert a.nodes() == {"a"}


def test_bad_records_rejected_counted_valid_flow(mesh, raw):
    a, b = mesh.node("a"), mesh.node("b")
    got = []
    b.watch("m/**", got.append)
    time.sleep(0.1)
    key = f"{b.prefix}m/raw"
    good = raw_record({"x": 1.0}, seq=1)
    raw.put(key, b"\xc1 not msgpack")
    raw.put(key, good[:-3])
    raw.put(key, raw_record({"x": float("nan")}, seq=2))
    raw.put(key, raw_record({1: "int key"}, seq=3))
    raw.put(key, raw_record({"x": 1.0}, seq=4, timestamp=time.time() + 60))
    raw.put(key, good)
    a.write("m/ok", {"fine": True})
    assert wait_for(lambda: len(got) == 2)
    rej = wait_for(lambda: b.stats()["rejected"] if b.stats()["rejected_total"] >= 5 else None)
    assert rej == {
        "garbage": 1,
        "truncated": 1,
        "not_finite": 1,
        "type": 1,
        "future_timestamp": 1,
    }
    assert {r.key for r in got} == {"m/raw", "m/ok"}


def test_registered_validator(mesh):
    a, b = mesh.node("a"), mesh.node("b")

    def need_p(d):
        if not 0 <= d["p"] <= 1:
            raise ValueError(f"p={d['p']} outside [0, 1]")

    b.register_validator("al/*", need_p)
    got = []
    b.watch("al/*", got.append)
    a.write("al/1", {"p": 3.0})
    a.write("al/2", {"p": 0.5})
    assert wait_for(lambda: got)
    assert wait_for(lambda: b.stats()["rejected"].get("validator") == 1)
    assert [r.key for r in got] == ["al/2"]


def test_monotonic_under_out_of_order(mesh, raw):
    b = mesh.node("b")
    b.watch("o", lambda r: None)
    time.sleep(0.1)
    key = f"{b.prefix}o"
    for seq in (1, 4, 2, 3, 6, 5):
        raw.put(key, raw_record({"s": seq}, seq=seq))
    assert wait_for(lambda: b.read("o") and b.read("o").seq == 6)
    # 5 comes after 6: the newest is applied before the last late one is counted
    assert wait_for(lambda: b.stats()["out_of_order"] == 3)
    s = b.stats()
    assert s["out_of_order"] == 3 and s["gaps"] == 3  # 1→4 misses 2, 4→6 misses 5
    assert b.read("o").value == {"s": 6}


def test_restart_versus_replay(mesh, raw):
    b = mesh.node("b")
    b.watch("r", lambda r: None)
    time.sleep(0.1)
    key = f"{b.prefix}r"
    now = time.time()
    raw.put(key, raw_record("old-1", incarnation=1, born=now - 5, seq=7))
    raw.put(key, raw_record("new-1", incarnation=2, born=now - 1, seq=1))  # restart
    assert wait_for(lambda: b.read("r") and b.read("r").value == "new-1")
    raw.put(key, raw_record("old-2", incarnation=1, born=now - 5, seq=8))  # replay
    assert wait_for(lambda: b.stats()["rejected"].get("replay") == 1)
    assert b.read("r").value == "new-1" and b.stats()["restarts"] == 1


def test_slow_watcher_does_not_stall_writer(mesh):
    a, b = mesh.node("a"), mesh.node("b")
    release = threading.Event()
    fast, slow = [], []
    b.watch("q", lambda r: (slow.append(r.seq), release.wait(10)), maxsize=4)
    b.watch("q", fast.append)
    for i in range(200):
        a.write("q", i)
    assert wait_for(lambda: len(fast) == 200)  # the writer and the fast watch went on
    assert [r.value for r in fast] == list(range(200))
    release.set()
    # the slow watch kept only the freshest of its backlog: its ring holds 4 samples, and of a
    # batch it keeps the freshest 4 records
    assert wait_for(lambda: slow and slow[-1] == 200)
    assert len(slow) <= 4 * 4 + 2 and slow[-4:] == [197, 198, 199, 200]
    stats = b.stats()  # what it lost shows as gaps (samples) or overflow (records of a batch)
    assert stats["gaps"] + stats["watch_overflow"] > 0


def test_write_errors(mesh):
    a = mesh.node("a")
    with pytest.raises(ValueError):
        a.write("x/*", 1)
    with pytest.raises(ValueError, match="not_finite"):
        a.write("x", {"v": float("inf")})
    a.write("x", 1, channel=Channel.BULK)
    with pytest.raises(ValueError, match="channel"):
        a.write("x", 1, channel=Channel.CONTROL)
    with pytest.raises(ValueError):
        Blackboard.open("bad/mission", "n")


def test_peer_mode_embedded():
    with Blackboard.open("p", "p1") as p1:
        assert p1.listen and p1.listen[0].startswith("tcp/127.0.0.1:")
        with Blackboard.open("p", "p2", connect=p1.listen) as p2:
            got = []
            p2.watch("k", got.append)
            p1.write("k", "hello")
            assert wait_for(lambda: got)
            assert got[0].value == "hello" and p2.nodes() >= {"p1", "p2"}


def test_config_file_overrides_defaults(tmp_path):
    from blackboard.config import free_port

    port = free_port()
    cfg = tmp_path / "z.json5"
    cfg.write_text(
        f"{{ mode: 'peer', listen: {{ endpoints: ['tcp/127.0.0.1:{port}'] }},"
        " transport: { link: { tx: { lease: 5000 } } } }"
    )
    conf, listen = build_config("peer", (), (), cfg)
    assert listen == [f"tcp/127.0.0.1:{port}"]
    assert conf.get_json("transport/link/tx/lease") == "5000"  # the file wins
    assert conf.get_json("scouting/multicast/enabled") == "false"  # our default elsewhere
    assert conf.get_json("timestamping/enabled") == "true"


def test_router_mode_blackboard_serves_clients():
    with Blackboard.open("rm", "hub", mode="router") as hub:
        ep = hub.listen
        with Blackboard.open("rm", "c1", mode="client", connect=ep) as c1:
            got = []
            hub.watch("x", got.append)
            c1.write("x", 5)
            assert wait_for(lambda: got)
            assert got[0].value == 5 and hub.nodes() >= {"hub", "c1"}


def test_a_closed_blackboard_refuses_writes_and_stops_membership_callbacks(mesh):
    a, b = mesh.node("a"), mesh.node("b")
    a.write("c/x", 1)
    events = []
    a.on_nodes(lambda event, node: events.append((event, node)))
    a.close()
    with pytest.raises(BlackboardError, match="closed"):
        a.write("c/x", 2)
    with pytest.raises(BlackboardError, match="closed"):
        a.write("c/new", 1)
    seen = len(events)
    b.close()  # b leaving is no event for a closed node
    time.sleep(0.3)
    assert len(events) == seen


def test_a_claimed_lossless_slot_delivers_a_whole_burst(mesh):
    """A watch finds a new writer a few milliseconds after its publisher appears, and a burst
    of bulk records sent meanwhile can be lost (Blackboard.claim: in 3 of 5 standalone runs,
    though rarely inside this suite). Claimed first, by a lossless node, all arrive."""
    a = mesh.node("a", lossless=True)
    b = mesh.node("b")
    got: list[int] = []
    b.watch("f", lambda r: got.append(r.seq), maxsize=1000)
    a.claim("f", Channel.BULK)
    assert a.read("f") is None  # a claim writes nothing
    time.sleep(0.5)  # the reader finds the writer (what a lockstep node's start-up gives)
    blob = bytes(60_000)
    for i in range(600):
        a.write("f", {"i": i, "b": blob}, channel=Channel.BULK)
    assert wait_for(lambda: got and got[-1] == 600)
    assert got == list(range(1, 601)), sorted(set(range(1, 601)) - set(got))[:10]


def test_claim_checks_the_owner_and_the_channel(mesh):
    a, b = mesh.node("a"), mesh.node("b")
    a.claim("c", Channel.TELEMETRY)
    a.claim("c", Channel.TELEMETRY)  # again: nothing changes
    with pytest.raises(ValueError, match="channel TELEMETRY"):
        a.claim("c", Channel.BULK)
    assert wait_for(lambda: _refused(b, "c"))
    assert a.write("c", 1, channel=Channel.TELEMETRY) == 1


def _refused(node, key: str) -> bool:
    try:
        node.claim(key, Channel.TELEMETRY)
    except SecondWriterError:
        return True
    return False


def test_lossless_publishers_block(mesh):
    """Lockstep nodes: no class drops a sample at a full queue (blackboard.qos)."""
    import zenoh

    plain, lossless = mesh.node("p"), mesh.node("l", lossless=True)
    for ch in (Channel.TELEMETRY, Channel.BULK):
        plain.claim(f"p{ch.name}", ch)
        lossless.claim(f"l{ch.name}", ch)
        assert plain._slots[f"p{ch.name}"].pub.congestion_control == zenoh.CongestionControl.DROP
        pub = lossless._slots[f"l{ch.name}"].pub
        assert pub.congestion_control == zenoh.CongestionControl.BLOCK
