"""The in-memory board: the Board face without a network, and imports without Zenoh."""

from __future__ import annotations

import subprocess
import sys

import pytest

from blackboard.board import Board
from blackboard.channel import Channel
from blackboard.errors import BlackboardError, RecordError, SecondWriterError
from blackboard.memory import MemoryBus


def test_write_read_watch_between_boards():
    bus = MemoryBus("m")
    a, b = bus.board("a"), bus.board("b")
    assert isinstance(a, Board)
    got = []
    b.watch("x/*", got.append)
    assert a.write("x/1", {"v": 1.0}) == 1
    assert a.write("x/1", {"v": 2.0}) == 2
    a.write("y", 3)  # not watched
    assert [(r.key, r.seq, r.value) for r in got] == [
        ("x/1", 1, {"v": 1.0}),
        ("x/1", 2, {"v": 2.0}),
    ]
    rec = b.read("x/1")
    assert rec.writer == "a" and rec.channel is Channel.CONTROL
    assert b.read("y").value == 3 and b.read("nothing") is None
    assert [r.key for r in b.query("**")] == ["x/1", "y"]
    assert b.stats()["received"]["control"] == 3 and a.stats()["sent"]["control"] == 3


def test_current_values_first_and_iterator_watch():
    bus = MemoryBus()
    a, b = bus.board("a"), bus.board("b")
    a.write("p/1", 1, Channel.TELEMETRY)
    w = b.watch("p/**")
    a.write("p/2/q", 2, Channel.TELEMETRY)
    assert [w.get(timeout=0).key, w.get(timeout=0).key] == ["p/1", "p/2/q"]
    assert w.get(timeout=0) is None
    w.close()
    assert list(w) == []
    with pytest.raises(BlackboardError):
        b.watch("p/1", print).get()


def test_one_writer_per_slot_and_takeover_after_leave():
    bus = MemoryBus()
    a, b = bus.board("a"), bus.board("b")
    events = []
    b.on_nodes(lambda ev, n: events.append((ev, n)))
    a.write("s", 1)
    with pytest.raises(SecondWriterError, match="already written by node 'a'"):
        b.write("s", 2)
    a.close()
    assert ("leave", "a") in events and b.nodes() == {"b"}
    assert b.write("s", 3) == 1
    with pytest.raises(BlackboardError, match="closed"):
        a.write("t", 1)


def test_values_and_validators_are_checked():
    bus = MemoryBus()
    a, b = bus.board("a"), bus.board("b")
    with pytest.raises(RecordError, match="not_finite"):
        a.write("x", float("nan"))
    with pytest.raises(ValueError):
        a.write("x/*", 1)
    a.write("c", 1, Channel.BULK)
    with pytest.raises(ValueError, match="channel"):
        a.write("c", 1, Channel.CONTROL)

    def positive(v):
        if v <= 0:
            raise ValueError("not positive")

    b.register_validator("n/*", positive)
    a.write("n/1", -1)
    a.write("n/2", 5)
    assert b.read("n/1") is None and b.read("n/2").value == 5
    assert b.stats()["rejected"] == {"validator": 1}
    assert a.read("n/1").value == -1  # the check is b's, not a's


def test_a_callback_may_write():
    bus = MemoryBus()
    a, b = bus.board("a"), bus.board("b")
    b.watch("ping", lambda rec: b.write("pong", rec.value + 1))
    a.write("ping", 1)
    assert a.read("pong").value == 2


def test_board_types_records_and_channels_import_without_zenoh():
    code = (
        "import sys\n"
        "from blackboard import Board, Channel, Record, MemoryBoard, BlackboardError\n"
        "from blackboard.board import Board\n"
        "from blackboard.memory import MemoryBus\n"
        "MemoryBus().board('a').write('k', 1, Channel.TELEMETRY)\n"
        "assert 'zenoh' not in sys.modules, 'zenoh was imported'\n"
        "from blackboard import Blackboard\n"
        "assert 'zenoh' in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_the_writer_deletes_its_slot():
    bus = MemoryBus()
    a, b = bus.board("a"), bus.board("b")
    a.write("s", 1)
    with pytest.raises(BlackboardError):
        b.delete("s")
    assert a.delete("s") == 2
    assert a.read("s") is None and b.read("s") is None
    assert a.write("s", 3) == 3 and b.read("s").value == 3
