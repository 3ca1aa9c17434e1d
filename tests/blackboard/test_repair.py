"""Gap repair of CONTROL slots (blackboard.repair): records that never reached a reader are
asked of their writer and delivered in order, before the record that revealed the gap."""

from __future__ import annotations

import time

import zenoh

from blackboard import Channel
from blackboard.record import Record
from blackboard.repair import HISTORY_RECORDS, Repairer
from tests.blackboard.helpers import wait_for


class _LossyPublisher:
    """A slot's publisher that loses the puts whose number is in ``lose`` (1-based): what a
    reset link does to the records in flight, below Zenoh's own sequence numbers (so Zenoh's
    recovery cannot see the loss either)."""

    def __init__(self, pub, lose: set[int]) -> None:
        self._pub, self._lose, self._n = pub, lose, 0

    def put(self, *args, **kwargs) -> None:
        self._n += 1
        if self._n not in self._lose:
            self._pub.put(*args, **kwargs)

    def __getattr__(self, name):
        return getattr(self._pub, name)


def _lossy(node, key: str, lose: set[int]) -> None:
    """Make ``node``'s slot ``key`` (written once already) lose the next puts in ``lose``."""
    slot = node._slots[key]
    slot.pub = _LossyPublisher(slot.pub, lose)
    node._writer.attach(slot)


def test_a_control_gap_is_repaired_from_the_writer_in_order(mesh) -> None:
    a, b = mesh.node("a"), mesh.node("b")
    got: list[int] = []
    b.watch("uav/x/reading", lambda r: got.append(r.value))
    assert wait_for(lambda: "a" in b.nodes())
    a.write("uav/x/reading", 0)
    assert wait_for(lambda: got == [0])
    _lossy(a, "uav/x/reading", {2, 3, 4})  # values 2, 3, 4 never leave a
    for i in range(1, 9):
        a.write("uav/x/reading", i)
        time.sleep(0.01)  # one sample per record (no batch)
    assert wait_for(lambda: len(got) == 9), got
    assert got == list(range(9))  # none lost, in order
    s = b.stats()
    assert s["repaired"] == 3 and s["gaps"] == 0 and s["repair_queries"] >= 1


def test_a_watch_with_its_own_bound_keeps_the_gap(mesh) -> None:
    """A watch given its own ``maxsize`` keeps the freshest records, as it asked: no repair
    unless it says ``repair=True``."""
    a, b = mesh.node("a"), mesh.node("b")
    plain: list[int] = []
    asked: list[int] = []
    b.watch("k", lambda r: plain.append(r.value), maxsize=64)
    b.watch("k", lambda r: asked.append(r.value), maxsize=64, repair=True)
    assert wait_for(lambda: "a" in b.nodes())
    a.write("k", 0)
    assert wait_for(lambda: plain == [0] and asked == [0])
    _lossy(a, "k", {1})
    for i in range(1, 4):
        a.write("k", i)
        time.sleep(0.01)
    assert wait_for(lambda: len(asked) == 4 and len(plain) == 3), (plain, asked)
    assert plain == [0, 2, 3] and asked == [0, 1, 2, 3]


def test_telemetry_gaps_are_not_repaired(mesh) -> None:
    a, b = mesh.node("a"), mesh.node("b")
    got: list[int] = []
    b.watch("p", lambda r: got.append(r.value))
    assert wait_for(lambda: "a" in b.nodes())
    a.write("p", 0, Channel.TELEMETRY)
    assert wait_for(lambda: got == [0])
    _lossy(a, "p", {1})
    for i in range(1, 3):
        a.write("p", i, Channel.TELEMETRY)
        time.sleep(0.01)
    assert wait_for(lambda: got[-1:] == [2])
    assert got == [0, 2] and b.stats()["repaired"] == 0 and b.stats()["gaps"] == 1


def test_the_writer_answers_only_its_own_incarnation_and_kept_records(mesh) -> None:
    a, b = mesh.node("a"), mesh.node("b")
    assert wait_for(lambda: "a" in b.nodes())
    n = HISTORY_RECORDS + 10
    for i in range(n):
        a.write("h", i)
    b.watch("h", lambda r: None)
    assert wait_for(lambda: b.read("h") is not None and b.read("h").seq == n)
    last = b.read("h")
    repair = Repairer(b._session, b.prefix, b._receiver.accept, lambda: False)
    first = last._replace(seq=0)  # ask for everything before the last record
    recs = repair(first, last)
    # the writer keeps its last HISTORY_RECORDS records (the last one included)
    assert [r.seq for r in recs] == list(range(n - HISTORY_RECORDS + 1, n))
    assert all(r.writer == "a" and r.value == r.seq - 1 for r in recs)
    other = first._replace(incarnation=last.incarnation + 1)
    # another incarnation's records: the writer holds none, and none are invented
    assert repair(other, last._replace(incarnation=other.incarnation, seq=3)) == []


def test_a_gap_nobody_can_fill_stays_a_gap(mesh) -> None:
    """No writer answers (it left): the repair gives up after its bounded retries."""
    b = mesh.node("b")
    repair = Repairer(b._session, b.prefix, b._receiver.accept, lambda: False)
    prev = Record("k", 1, "gone", 1, 0.0, Channel.CONTROL, 5, 0.0)
    assert repair(prev, prev._replace(seq=5)) == [] and repair.queries >= 2


def test_a_malformed_history_query_gets_the_current_value_only(mesh) -> None:
    a = mesh.node("a")
    for i in range(5):
        a.write("m", i)
    conf_session = mesh.node("c")._session
    replies = list(
        conf_session.get(
            zenoh.Selector(a.prefix + "m", "_bb_since=x;_bb_until=2;_bb_inc=1"), timeout=2.0
        )
    )
    assert len([r for r in replies if r.ok is not None]) == 1  # the current record, as a get


def test_a_rejoined_writer_is_asked_for_what_no_later_record_revealed(mesh) -> None:
    """The last record before a link went down (nothing after it shows the gap) arrives
    once its writer is seen to leave and come back."""
    a, b = mesh.node("a"), mesh.node("b")
    got: list[int] = []
    b.watch("uav/x/task", lambda r: got.append(r.value))
    assert wait_for(lambda: "a" in b.nodes())
    a.write("uav/x/task", 0)
    assert wait_for(lambda: got == [0])
    _lossy(a, "uav/x/task", {1, 2})
    a.write("uav/x/task", 1)
    a.write("uav/x/task", 2)
    time.sleep(0.3)
    assert got == [0]  # lost, and no later record tells
    b._resync.on_member("leave", "a")  # what membership reports across a link reset
    b._resync.on_member("join", "a")
    assert wait_for(lambda: got == [0, 1, 2]), got
    assert b.stats()["resyncs"] == 1 and b.stats()["repaired"] == 1


def test_a_first_join_asks_nothing(mesh) -> None:
    a, b = mesh.node("a"), mesh.node("b")
    b.watch("k", lambda r: None)
    assert wait_for(lambda: "a" in b.nodes())
    a.write("k", 1)
    time.sleep(0.2)
    s = b.stats()
    assert s["resyncs"] == 0 and s["repair_queries"] == 0


def test_a_resync_query_is_answered_by_that_writer_with_its_control_slots_only(mesh) -> None:
    a, b, c = mesh.node("a"), mesh.node("b"), mesh.node("c")
    a.write("s/ctl", 1)
    a.write("s/pose", 2, Channel.TELEMETRY)
    c.write("s/other", 3)
    assert wait_for(lambda: {"a", "c"} <= b.nodes())
    repair = Repairer(b._session, b.prefix, b._receiver.accept, lambda: False)
    assert wait_for(lambda: [r.key for r in repair.current("s/**", "a")] == ["s/ctl"])
