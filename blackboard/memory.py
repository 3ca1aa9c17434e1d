"""An in-memory blackboard for pure unit tests: the :class:`~blackboard.board.Board` face, no
network, no Zenoh, no threads.

Boards made by one :class:`MemoryBus` share slots as Zenoh nodes of one mission do: a write is
checked like a real one (generic value checks, one writer per slot), then delivered at once,
on the writer's thread and in write order, to every board's replica and to the watches that
match (a board sees its own writes, as a Zenoh session does). Validators registered on a board
apply to what that board receives, and what they refuse is counted in its ``stats()``::

    bus = MemoryBus("t")
    a, b = bus.board("a"), bus.board("b")
    got = []
    b.watch("x/*", got.append)
    a.write("x/1", {"v": 1.0})
    assert got[0].value == {"v": 1.0} and b.read("x/1").writer == "a"

What it does not model: loss, reordering, batching, late-joiner caches, clocks.
"""

from __future__ import annotations

import itertools
import queue
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from blackboard.channel import CHANNEL_COUNT, Channel
from blackboard.errors import BlackboardError, SecondWriterError
from blackboard.keys import check_chunk, check_key, key_matches
from blackboard.record import Record
from blackboard.values import DEFAULT_LIMITS, Limits, validate_value

_STOP = object()


class MemoryWatch:
    """A watch of a :class:`MemoryBoard`: calls its callback, or queues for iteration."""

    def __init__(
        self, board: MemoryBoard, keyexpr: str, callback: Callable[[Record], Any] | None
    ) -> None:
        self.keyexpr = keyexpr
        self._board = board
        self._callback = callback
        self._queue: queue.SimpleQueue | None = queue.SimpleQueue() if callback is None else None
        self.closed = False

    def _deliver(self, rec: Record) -> None:
        if self.closed:
            return
        if self._queue is not None:
            self._queue.put(rec)
        elif self._callback is not None:
            self._callback(rec)

    def get(self, timeout: float | None = None) -> Record | None:
        """Next record of an iterator watch, or ``None`` after ``timeout`` s or on close."""
        if self._queue is None:
            raise BlackboardError("this watch delivers to a callback; it cannot be read")
        try:
            rec = self._queue.get(timeout=timeout)
        except queue.Empty:
            return None
        if rec is _STOP:
            self._queue.put(_STOP)
            return None
        return rec

    def __iter__(self) -> Iterator[Record]:
        while (rec := self.get()) is not None:
            yield rec

    def drain(self, timeout: float) -> bool:
        """Delivery is synchronous here: nothing is ever queued behind the callback."""
        return True

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self._board._drop(self)
            if self._queue is not None:
                self._queue.put(_STOP)


class MemoryBus:
    """The shared memory of one mission's :class:`MemoryBoard` nodes."""

    def __init__(self, mission: str = "memory", *, limits: Limits = DEFAULT_LIMITS) -> None:
        self.mission = check_chunk(mission, "mission")
        self.limits = limits
        self.boards: dict[str, MemoryBoard] = {}
        self._owner: dict[str, str] = {}  # slot -> its writer
        self._incarnations = itertools.count(1)
        self.lock = threading.RLock()

    def board(self, node: str) -> MemoryBoard:
        """Open (or return the open) board of ``node``; other boards see it join."""
        with self.lock:
            if node not in self.boards:
                self.boards[node] = MemoryBoard(self, node, next(self._incarnations))
                self._membership("join", node)
            return self.boards[node]

    def _membership(self, event: str, node: str) -> None:
        for b in list(self.boards.values()):
            b._node_event(event, node)

    def _leave(self, board: MemoryBoard) -> None:
        with self.lock:
            if self.boards.get(board.node) is board:
                del self.boards[board.node]
                for key in [k for k, w in self._owner.items() if w == board.node]:
                    del self._owner[key]
                self._membership("leave", board.node)

    def _claim(self, key: str, node: str) -> None:
        owner = self._owner.setdefault(key, node)
        if owner != node:
            raise SecondWriterError(
                f"slot {key!r} is already written by node {owner!r}; node {node!r} may not write it"
            )

    def _publish(self, rec: Record) -> None:
        for b in list(self.boards.values()):
            b._receive(rec)


class MemoryBoard:
    """One node of a :class:`MemoryBus`; see the module docstring."""

    def __init__(self, bus: MemoryBus, node: str, incarnation: int) -> None:
        self.bus = bus
        self.node = check_chunk(node, "node")
        self.mission = bus.mission
        self.incarnation = incarnation
        self.born = time.time()
        self._seq: dict[str, int] = {}
        self._channel: dict[str, Channel] = {}
        self._replica: dict[str, Record] = {}
        self._watches: list[MemoryWatch] = []
        self._validators: list[tuple[str, Callable[[Any], Any]]] = []
        self._node_cbs: list[Callable[[str, str], Any]] = []
        self._nodes: set[str] = set(bus.boards) | {self.node}
        self._sent = [0] * CHANNEL_COUNT
        self._received = [0] * CHANNEL_COUNT
        self._rejected: dict[str, int] = {}
        self.closed = False

    def write(self, key: str, value: Any, channel: Channel = Channel.CONTROL) -> int:
        """Publish ``value`` to slot ``key`` and deliver it to every board; its seq."""
        if self.closed:
            raise BlackboardError(f"board {self.node!r} is closed: cannot write {key!r}")
        check_key(key, pattern=False)
        channel = Channel(channel)
        validate_value(value, self.bus.limits)
        with self.bus.lock:
            self._take(key, channel)
            seq = self._seq[key] = self._seq.get(key, 0) + 1
            rec = Record(
                key, value, self.node, seq, time.time(), channel, self.incarnation, self.born
            )
            self._sent[channel] += 1
            self.bus._publish(rec)
        return seq

    def write_many(
        self, key: str, values: Sequence[Any], channel: Channel = Channel.CONTROL
    ) -> list[int]:
        """:meth:`write` of each value in order (in memory, a burst is no different)."""
        return [self.write(key, v, channel) for v in values]

    def claim(self, key: str, channel: Channel = Channel.CONTROL) -> None:
        """Take slot ``key`` on ``channel`` without writing (in memory nothing can be lost
        meanwhile: this only checks the owner and the channel, as :meth:`write` would)."""
        if self.closed:
            raise BlackboardError(f"board {self.node!r} is closed: cannot claim {key!r}")
        check_key(key, pattern=False)
        channel = Channel(channel)
        with self.bus.lock:
            self._take(key, channel)

    def _take(self, key: str, channel: Channel) -> None:
        """Open slot ``key`` on ``channel`` for this board, or check it is (the bus lock held)."""
        if self._channel.setdefault(key, channel) is not channel:
            raise ValueError(
                f"slot {key!r} was opened on channel {self._channel[key].name}, not {channel.name}"
            )
        self.bus._claim(key, self.node)

    def delete(self, key: str) -> int:
        """Delete slot ``key``, which this board writes: every board forgets it."""
        with self.bus.lock:
            if self.closed or self.bus._owner.get(key) != self.node:
                raise BlackboardError(f"node {self.node!r} does not write slot {key!r}")
            seq = self._seq[key] = self._seq[key] + 1
            for b in list(self.bus.boards.values()):
                b._replica.pop(key, None)
        return seq

    def _receive(self, rec: Record) -> None:
        for pattern, fn in self._validators:
            if key_matches(pattern, rec.key):
                try:
                    fn(rec.value)
                except Exception:  # a check raising rejects the record, as on the network
                    self._rejected["validator"] = self._rejected.get("validator", 0) + 1
                    return
        self._replica[rec.key] = rec
        self._received[rec.channel] += 1
        for w in list(self._watches):
            if key_matches(w.keyexpr, rec.key):
                w._deliver(rec)

    def read(self, key: str) -> Record | None:
        """The current record of slot ``key`` as this board received it, or ``None``."""
        return self._replica.get(key)

    def watch(
        self,
        keyexpr: str,
        callback: Callable[[Record], Any] | None = None,
        *,
        maxsize: int | None = None,
    ) -> MemoryWatch:
        """Deliver records of slots matching ``keyexpr``, current values first."""
        check_key(keyexpr, pattern=True)
        if self.closed:
            raise BlackboardError("board is closed")
        w = MemoryWatch(self, keyexpr, callback)
        with self.bus.lock:
            current = [r for k, r in sorted(self._replica.items()) if key_matches(keyexpr, k)]
            self._watches.append(w)
            for rec in current:
                w._deliver(rec)
        return w

    def replicate(self, keyexpr: str) -> MemoryWatch:
        """A watch that delivers nothing (every slot is replicated here anyway)."""
        return self.watch(keyexpr, lambda rec: None)

    def query(self, keyexpr: str, timeout: float = 2.0) -> list[Record]:
        """The current records of slots matching ``keyexpr``, sorted by key."""
        check_key(keyexpr, pattern=True)
        return [r for k, r in sorted(self._replica.items()) if key_matches(keyexpr, k)]

    def nodes(self) -> set[str]:
        return set(self._nodes)

    def on_nodes(self, callback: Callable[[str, str], Any]) -> None:
        self._node_cbs.append(callback)
        for node in sorted(self._nodes):
            callback("join", node)

    def _node_event(self, event: str, node: str) -> None:
        if event == "join":
            self._nodes.add(node)
        else:
            self._nodes.discard(node)
        for cb in list(self._node_cbs):
            cb(event, node)

    def register_validator(self, keyexpr: str, fn: Callable[[Any], Any]) -> None:
        check_key(keyexpr, pattern=True)
        self._validators.append((keyexpr, fn))

    def stats(self) -> dict[str, Any]:
        names = [c.name.lower() for c in Channel]
        return {
            "node": self.node,
            "mission": self.mission,
            "sent": dict(zip(names, self._sent, strict=True)),
            "received": dict(zip(names, self._received, strict=True)),
            "rejected": dict(self._rejected),
            "rejected_total": sum(self._rejected.values()),
            "slots": len(self._replica),
            "nodes": sorted(self._nodes),
        }

    def _drop(self, w: MemoryWatch) -> None:
        if w in self._watches:
            self._watches.remove(w)

    def close(self) -> None:
        """Leave the bus (idempotent): others see this node leave and may take its slots."""
        if self.closed:
            return
        self.closed = True
        for w in list(self._watches):
            w.close()
        self.bus._leave(self)

    def __enter__(self) -> MemoryBoard:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
