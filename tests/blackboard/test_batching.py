"""Bursts travel as batches, large bytes as blob records: the wire formats and their guarantees."""

from __future__ import annotations

import threading
import time

import msgpack
import numpy as np
import pytest
import zenoh

from blackboard.codec import Limits, RecordError, decode_sample
from blackboard.qos import Channel
from blackboard.writer import BLOB_MIN, NO_BATCHING, Batching

from .helpers import wait_for


def _samples(raw: zenoh.Session, keyexpr: str) -> tuple[list, zenoh.Subscriber]:
    got: list = []
    sub = raw.declare_subscriber(
        keyexpr,
        lambda s: got.append(
            (
                str(s.key_expr),
                s.payload.to_bytes(),
                None if s.attachment is None else s.attachment.to_bytes(),
            )
        ),
    )
    return got, sub


def test_burst_travels_in_batches_and_arrives_whole_in_order(mesh, raw):
    a, b = mesh.node("a"), mesh.node("b")
    got = []
    b.watch("burst", got.append, maxsize=5000)
    samples, sub = _samples(raw, f"{a.prefix}burst")
    time.sleep(0.2)
    n = 3000
    t_start = time.time()
    for i in range(n):
        a.write("burst", {"i": i, "pos": [float(i), 0.0]})
    assert wait_for(lambda: len(got) == n)
    assert [r.value["i"] for r in got] == list(range(n))
    assert [r.seq for r in got] == list(range(1, n + 1))
    assert b.read("burst").seq == n
    # records inside a batch take its HLC time plus the monotonic time since: never backwards,
    # and on the writer's clock
    times = [r.timestamp for r in got]
    assert all(t1 <= t2 for t1, t2 in zip(times, times[1:], strict=False))
    assert t_start - 1.0 < times[0] and times[-1] < time.time() + 1.0
    stats = b.stats()
    assert stats["gaps"] == 0 and stats["rejected_total"] == 0
    assert stats["received"]["control"] == n
    # fewer samples than records on the wire: the burst was batched
    assert wait_for(lambda: sum(len(decode_sample(p, att)[4]) for _, p, att in samples) == n)
    assert len(samples) < n / 4
    assert 0 < a.stats()["batches"] < len(samples)
    assert a.stats()["sent"]["control"] == n  # records, however they travelled
    sub.undeclare()


def test_a_lone_write_leaves_at_once_as_one_record(mesh, raw):
    a = mesh.node("a")
    samples, sub = _samples(raw, f"{a.prefix}lone")
    time.sleep(0.2)
    a.write("lone", 1)
    time.sleep(0.01)
    a.write("lone", 2)  # 10 ms later: not a burst
    assert wait_for(lambda: len(samples) == 2)
    # a plain zenoh + msgpack client reads each as one 8-element record
    for (_, payload, att), value in zip(samples, (1, 2), strict=True):
        env = msgpack.unpackb(payload)
        assert att is None and len(env) == 8 and env[7] == value
    sub.undeclare()


def test_batch_format_is_readable_by_a_plain_msgpack_client(mesh, raw):
    a = mesh.node("a")
    samples, sub = _samples(raw, f"{a.prefix}fmt")
    time.sleep(0.2)
    for i in range(50):
        a.write("fmt", i)
    a.flush()
    values = []
    assert wait_for(lambda: len(samples) >= 2)
    time.sleep(0.1)
    for _, payload, _ in samples:
        env = msgpack.unpackb(payload)
        if len(env) == 8:  # [1, writer, incarnation, born, seq, t, channel, value]
            values.append(env[7])
        else:  # [1, writer, incarnation, born, channel, [[seq, t, value], ...]]
            assert len(env) == 6 and env[0] == 1 and env[1] == "a" and env[4] == 0
            values.extend(v for _, _, v in env[5])
    assert values == list(range(50))
    sub.undeclare()


def test_records_of_several_slots_leave_in_write_order(mesh):
    a, b = mesh.node("a"), mesh.node("b")
    order = []
    lock = threading.Lock()

    def seen(rec):
        with lock:
            order.append((rec.key, rec.value))

    b.watch("o/**", seen, maxsize=5000)
    time.sleep(0.2)
    # a burst on o/x, then one record on o/y: o/y must not overtake the end of the burst
    for i in range(200):
        a.write("o/x", i)
    a.write("o/y", "after")
    assert wait_for(lambda: len(order) == 201)
    assert order[-1] == ("o/y", "after")


def test_the_tail_of_a_burst_leaves_without_another_write(mesh):
    a, b = mesh.node("a", batching=Batching(delay=0.05)), mesh.node("b")
    got = []
    b.watch("tail", got.append)
    time.sleep(0.2)
    for i in range(10):
        a.write("tail", i)
    # no flush, no further write: the flusher sends the open batch after its delay
    assert wait_for(lambda: len(got) == 10, timeout=3.0)
    assert got[-1].value == 9


def test_a_pause_longer_than_the_delay_still_sends_by_the_delay(mesh):
    # idle above delay: the flusher must not wait for the pause, the delay bounds the batch
    slow = Batching(window=1.0, delay=0.1, idle=30.0)
    a, b = mesh.node("a", batching=slow), mesh.node("b")
    got = []
    b.watch("paused", got.append)
    time.sleep(0.2)
    for i in range(5):
        a.write("paused", i)
        time.sleep(0.005)
    assert wait_for(lambda: len(got) == 5, timeout=3.0)
    assert a._writer.batches >= 1  # they travelled as a batch, sent by the flusher


def test_write_many_is_one_sample_however_slowly_its_batch_would_leave(mesh, raw):
    # a batch leaves after 1 us here: write() of a burst goes out nearly record by record;
    # write_many() of the same burst is one sample, its records whole and in order
    b = mesh.node("b")
    got = []
    b.watch("many/*", got.append, maxsize=500)
    a = mesh.node("a", batching=Batching(delay=1e-6, idle=1e-6))
    samples, sub = _samples(raw, f"{a.prefix}many/*")
    time.sleep(0.2)
    poses = [{"i": i, "pos": [float(i), 0.0, 30.0]} for i in range(40)]
    for value in poses:
        a.write("many/one", value)
    seqs = a.write_many("many/burst", poses)
    assert seqs == list(range(1, 41))
    assert wait_for(lambda: len(got) == 80)
    burst = [r for r in got if r.key == "many/burst"]
    assert [r.value for r in burst] == poses and [r.seq for r in burst] == seqs
    assert wait_for(lambda: sum(k.endswith("many/burst") for k, _, _ in samples) == 1)
    assert sum(k.endswith("many/one") for k, _, _ in samples) > 1
    assert a.read("many/burst").seq == 40  # the local replica has the last one
    assert a.write_many("many/burst", []) == []
    with pytest.raises(ValueError, match="channel"):  # the slot's channel is checked first
        a.write_many("many/burst", poses[:2], Channel.TELEMETRY)
    sub.undeclare()


def test_write_many_respects_batching_off(mesh, raw):
    a = mesh.node("a", batching=NO_BATCHING)
    samples, sub = _samples(raw, f"{a.prefix}off")
    time.sleep(0.2)
    assert a.write_many("off", list(range(10))) == list(range(1, 11))
    assert wait_for(lambda: len(samples) == 10)
    sub.undeclare()


def test_close_sends_the_pending_batch(mesh):
    b = mesh.node("b")
    got = []
    b.watch("closing", got.append)
    a = mesh.node("a", batching=Batching(delay=30.0))
    time.sleep(0.2)
    for i in range(20):
        a.write("closing", i)
    a.close()
    assert wait_for(lambda: len(got) == 20, timeout=3.0)


def test_batching_can_be_turned_off(mesh, raw):
    a = mesh.node("a", batching=NO_BATCHING)
    samples, sub = _samples(raw, f"{a.prefix}off")
    time.sleep(0.2)
    for i in range(100):
        a.write("off", i)
    assert wait_for(lambda: len(samples) == 100)
    sub.undeclare()


def test_bad_batching_is_refused():
    with pytest.raises(ValueError, match="batching"):
        Batching(delay=0.0)


def test_late_joiner_and_query_get_the_newest_record_of_a_batch(mesh):
    a = mesh.node("a")
    for i in range(100):
        a.write("hist", i)
    a.flush()
    b = mesh.node("b")
    got = []
    b.watch("hist", got.append)
    assert wait_for(lambda: got and got[-1].value == 99)
    c = mesh.node("c")
    (rec,) = c.query("hist")
    assert rec.value == 99 and rec.seq == 100 and rec.writer == "a"


def test_blob_records_carry_bytes_without_an_envelope_copy(mesh, raw):
    a, b = mesh.node("a"), mesh.node("b")
    got = []
    b.watch("img", got.append)
    samples, sub = _samples(raw, f"{a.prefix}img")
    time.sleep(0.2)
    blob = bytes(np.random.default_rng(1).integers(0, 256, 70_000, dtype=np.uint8))
    a.write("img", blob, channel=Channel.BULK)
    assert wait_for(lambda: got and samples)
    rec = got[0]
    assert rec.value == blob and type(rec.value) is bytes and rec.channel is Channel.BULK
    _, payload, att = samples[0]
    assert payload == blob  # the payload is the bytes themselves
    head = msgpack.unpackb(att)  # the attachment is the envelope with a nil value
    assert len(head) == 8 and head[1] == "a" and head[4] == 1 and head[7] is None
    c = mesh.node("c")
    (queried,) = c.query("img")
    assert queried.value == blob
    assert len(blob) >= BLOB_MIN
    sub.undeclare()


def test_a_batch_with_bad_entries_keeps_the_good_ones(mesh, raw):
    b = mesh.node("b")
    got = []
    b.watch("mix", got.append)
    time.sleep(0.2)
    now = time.time()
    entries = [[1, now, 1.0], [2, now, "not", "three"], [3, now, float("nan")], [4, now, 4.0]]
    raw.put(f"{b.prefix}mix", msgpack.packb([1, "w", 5, now - 1, 0, entries]))
    assert wait_for(lambda: len(got) == 2)
    assert [r.value for r in got] == [1.0, 4.0]
    assert wait_for(lambda: b.stats()["rejected_total"] == 2)
    rejected = b.stats()["rejected"]
    assert rejected.get("envelope") == 1 and rejected.get("not_finite") == 1


def test_decode_sample_rejects_malformed_batches_and_blobs():
    now = time.time()
    with pytest.raises(RecordError) as err:
        decode_sample(msgpack.packb([1, "w", 5, now, 0, []]))
    assert err.value.reason == "envelope"
    with pytest.raises(RecordError) as err:
        decode_sample(msgpack.packb([1, "", 5, now, 0, [[1, now, 1]]]))  # no writer
    assert err.value.reason == "envelope"
    *_, entries, errors = decode_sample(
        msgpack.packb([1, "w", 5, now, 0, [[2, now, 1], [1, now, 2]]])  # seq goes back
    )
    assert [e[0] for e in entries] == [2] and errors[0].reason == "envelope"
    head = msgpack.packb([1, "w", 5, now, 1, now, 2, "not nil"])
    with pytest.raises(RecordError) as err:
        decode_sample(b"payload", head)
    assert err.value.reason == "envelope"
    with pytest.raises(RecordError) as err:
        decode_sample(b"payload", b"\xc1garbage")
    assert err.value.reason == "garbage"


def test_batches_respect_the_record_size_limit(mesh):
    small = Limits(max_record_bytes=1000)
    a, b = mesh.node("a", limits=small), mesh.node("b", limits=small)
    got = []
    b.watch("lim", got.append, maxsize=1000)
    time.sleep(0.2)
    for i in range(300):
        a.write("lim", {"i": i, "note": "é" * 40})
    assert wait_for(lambda: len(got) == 300)
    assert b.stats()["rejected_total"] == 0


def test_threads_writing_bursts_to_their_own_slots_lose_nothing(mesh):
    a, b = mesh.node("a"), mesh.node("b")
    got: dict[str, list[int]] = {"th/0": [], "th/1": [], "th/2": []}
    lock = threading.Lock()

    def seen(rec):
        with lock:
            got[rec.key].append(rec.seq)

    b.watch("th/*", seen, maxsize=10_000)
    time.sleep(0.2)
    n = 2000

    def burst(key: str) -> None:
        for i in range(n):
            a.write(key, i)

    threads = [threading.Thread(target=burst, args=(k,)) for k in got]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert wait_for(lambda: all(len(v) == n for v in got.values()))
    assert all(v == list(range(1, n + 1)) for v in got.values())
    assert b.stats()["gaps"] == 0
