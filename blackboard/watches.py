"""Watches: a thread per watch takes its samples, has them accepted, and delivers what is new.

Zenoh hands a watch's samples to a bounded ring (Rust side, drop-oldest, never blocks the
network). The watch's own thread calls the ``accept`` function it was handed (the node's
receive path: decode, check, apply to the replica; :mod:`blackboard.receive`) and delivers
the accepted records that are new *to this watch* -- by the same :func:`~blackboard.replica.order`
rule as the replica -- to the callback, or to a bounded queue for the iterating code. A slow
watcher thus only loses its own oldest records (seen as ``gaps``/``watch_overflow``), it never
stalls a writer. A CONTROL record that skips seqs of its slot first has the records in between
asked of their writer (``repair``, :mod:`blackboard.repair`), so that they are delivered in
order before it. A watch knows nothing of the Blackboard: the data flows one way.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from blackboard.channel import CHANNEL_COUNT, Channel
from blackboard.errors import BlackboardError
from blackboard.keys import key_matches
from blackboard.lifecycle import undeclare
from blackboard.record import Record
from blackboard.replica import ADVANCE, DUPLICATE, OUT_OF_ORDER, REPLAY, RESTART, order

log = logging.getLogger("blackboard")

_STOP = object()
CONTROL = Channel.CONTROL
#: a draining watch is done once its thread has waited this long (s) on an empty ring
DRAIN_SETTLE = 0.05


class Watch:
    """A watch on a key expression: ``.close()`` ends it; iterable when made without callback.

    Made by :meth:`blackboard.Blackboard.watch` (and ``replicate``); ``accept(sample, key)``
    returns a sample's accepted records, ``node_closed()`` tells whether the node is closing
    (a callback failing then is no error), ``on_close(watch)`` is called once on close.
    """

    def __init__(
        self,
        keyexpr: str,
        accept: Callable[[Any, str | None], Sequence[Record] | None],
        callback: Callable[[Record], Any] | None,
        maxsize: int,
        *,
        deliver: bool = True,
        node_closed: Callable[[], bool] = lambda: False,
        on_close: Callable[[Watch], None] = lambda w: None,
        name: str = "",
        repair: Callable[[Record | None, Record], Sequence[Record]] | None = None,
    ) -> None:
        self.keyexpr = keyexpr
        self._slot_key = None if "*" in keyexpr else keyexpr  # the one slot it covers, if so
        self._accept = accept
        self._callback = callback
        self.maxsize = max(1, int(maxsize))
        self._deliver = deliver
        self._node_closed = node_closed
        self._on_close = on_close
        self._name = name or keyexpr
        self._repair = repair if deliver else None  # a replicating watch needs only the latest
        # A resync offers from another thread, rarely; the watch thread offers on every
        # sample, where a lock cost 10-20 % of the in-process 64 B throughput (measured).
        # So the watch thread takes the lock only while a resync says it is coming, and
        # the two flags are set and read in Dekker's order (each thread sets its own flag
        # and then reads the other's).
        self._offer_lock = threading.Lock()
        self._resync_on = False  # a resync thread wants to offer
        self._offering = False  # the watch thread is offering without the lock
        self._queue: queue.SimpleQueue | None = (
            queue.SimpleQueue() if callback is None and deliver else None
        )
        self._last: dict[str, Record] = {}
        self._closed = False
        self._errors = 0
        self.received = [0] * CHANNEL_COUNT  # per channel; only the watch thread writes these
        self.overflow = 0
        self.gaps = 0
        self.repaired = 0  # records of CONTROL gaps fetched from their writer
        self.out_of_order = 0
        self.duplicates = 0
        self.delivered: dict[str, int] = {}  # per slot: records handed to the callback/queue
        self._thread: threading.Thread | None = None
        self._undeclare: list[Any] = []  # Zenoh entities to undeclare on close
        self._pending: list[Record] = []  # replica records offered before the thread starts
        self._waiting = False  # the thread waits for a sample (it has handled all it got)
        self._taken = 0  # samples the thread has taken from the ring

    def start(self, recv: Callable[[], Any], initial: list[Record], entities: list[Any]) -> None:
        """Deliver ``initial`` (the replica's records it covers), then what ``recv`` returns
        until it raises (the ring is closed); ``entities`` are undeclared on close."""
        self._pending = initial
        self._undeclare = entities
        self._thread = threading.Thread(
            target=self._run, args=(recv,), name=f"bb-watch-{self._name}", daemon=True
        )
        self._thread.start()

    def _run(self, recv: Callable[[], Any]) -> None:
        accept, offer, key = self._accept, self._offer, self._slot_key
        received = self.received
        pending, self._pending = self._pending, []
        for rec in pending:
            offer((rec,))
        while True:
            self._waiting = True
            try:
                sample = recv()
            except Exception:  # the ring is closed: subscriber undeclared or session closed
                break
            self._waiting = False
            self._taken += 1
            try:
                recs = accept(sample, key)
                if recs is not None:
                    received[recs[0].channel] += len(recs)
                    self._offering = True
                    if self._resync_on:
                        self._offering = False
                        with self._offer_lock:
                            offer(recs)
                    else:
                        offer(recs)
                        self._offering = False
            except Exception:  # never let one record kill the watch
                log.exception("watch %s: unexpected error on a sample", self._name)
        if self._queue is not None:
            self._queue.put(_STOP)

    @property
    def repairs(self) -> bool:
        """Whether this watch repairs CONTROL gaps (:mod:`blackboard.repair`)."""
        return self._repair is not None and not self._closed

    def behind(self, key: str, writer: str, incarnation: int, born: float, seq: int) -> bool:
        """Whether this repairing watch covers ``key`` and has not delivered its record ``seq``
        of ``writer`` (:mod:`blackboard.heads`): it holds none of the slot, or an older one of
        that writer."""
        if not self.repairs or not key_matches(self.keyexpr, key):
            return False
        prev = self._last.get(key)
        return prev is None or order(prev, writer, incarnation, born, seq) in (ADVANCE, RESTART)

    def resync(self, rec: Record) -> None:
        """Offer ``rec``, a slot's current record asked of its rejoined writer: delivered (after
        the gap before it is repaired) only if it is new to this watch."""
        with self._offer_lock:  # one resync at a time
            self._resync_on = True
            try:
                while self._offering:  # the watch thread finishes its unlocked offer
                    time.sleep(0.001)
                prev = self._last.get(rec.key)
                if prev is not None:
                    verdict = order(prev, rec.writer, rec.incarnation, rec.born, rec.seq)
                    if verdict not in (ADVANCE, RESTART):
                        return  # nothing missed (or not this writer's slot for this watch)
                self._offer((rec,))
            finally:
                self._resync_on = False

    def _offer(self, recs: Sequence[Record]) -> None:
        """Deliver what is new in ``recs``: records of one slot and writer, in increasing seq."""
        first, last = recs[0], recs[-1]
        prev = self._last.get(first.key)
        verdict = order(prev, last.writer, last.incarnation, last.born, last.seq)
        if verdict == ADVANCE:
            if first.seq <= prev.seq:  # part of a batch this watch has already delivered
                recs = [r for r in recs if r.seq > prev.seq]
                first = recs[0]
            if first.seq > prev.seq + 1:
                recs = self._repaired(prev, recs)  # blocks this watch only, a few s at most
                first = recs[0]
            self.gaps += first.seq - prev.seq - 1
        elif prev is None and first.seq > 1:  # the first record seen: those just before it
            recs = self._repaired(None, recs)
            first = recs[0]
        elif verdict == DUPLICATE:
            self.duplicates += 1
            return
        elif verdict == OUT_OF_ORDER:
            self.out_of_order += 1
            return
        elif verdict == REPLAY:  # not new to this watch (the replica has refused it already)
            return
        self._last[first.key] = last
        self.gaps += last.seq - first.seq + 1 - len(recs)
        if not self._deliver or self._closed:
            return
        if len(recs) > self.maxsize:  # a batch bigger than the watch's bound: freshest wins
            self.overflow += len(recs) - self.maxsize
            recs = recs[-self.maxsize :]
        self.delivered[first.key] = self.delivered.get(first.key, 0) + len(recs)
        q = self._queue
        if q is None:
            cb = self._callback
            for rec in recs:
                try:
                    cb(rec)
                except Exception:
                    if self._node_closed():  # the node closed while the callback ran
                        log.debug("watch callback on %r ended by close", self.keyexpr)
                        return
                    self._errors += 1
                    if self._errors <= 3:
                        log.exception("watch callback on %r failed", self.keyexpr)
            return
        for rec in recs:
            if q.qsize() >= self.maxsize:
                try:
                    dropped = q.get_nowait()
                    self.overflow += 1
                    if dropped is not _STOP:
                        self.delivered[dropped.key] -= 1
                except queue.Empty:
                    pass
            q.put(rec)

    def _repaired(self, prev: Record | None, recs: Sequence[Record]) -> Sequence[Record]:
        """``recs`` after the CONTROL records before them that the writer still holds (since
        ``prev``, or its last few if ``None``: :class:`blackboard.repair.Repairer`)."""
        if self._repair is None or recs[0].channel is not CONTROL:
            return recs
        found = self._repair(prev, recs[0])
        if not found:
            return recs
        self.repaired += len(found)
        self.received[CONTROL] += len(found)
        return [*found, *recs]

    def ledger(self) -> dict[str, list[Any]]:
        """Per slot ``[channel, records delivered]`` (delivery accounting, ``Board.ledger``)."""
        out = {}
        for key, n in list(self.delivered.items()):
            last = self._last.get(key)
            out[key] = [last.channel.name.lower() if last is not None else "control", n]
        return out

    def forget(self, keys: list[str]) -> None:
        """Forget this watch's view of ``keys`` (slots nobody writes any more)."""
        for key in keys:
            self._last.pop(key, None)

    def get(self, timeout: float | None = None) -> Record | None:
        """Next record of an iterator watch, or ``None`` after ``timeout`` s or on close."""
        if self._queue is None:
            raise BlackboardError("this watch delivers to a callback; it cannot be read")
        if self._closed and self._queue.empty():
            return None
        try:
            rec = self._queue.get(timeout=timeout)
        except queue.Empty:
            return None
        if rec is _STOP:
            self._queue.put(_STOP)  # keep the end mark for other readers
            return None
        return rec

    def __iter__(self) -> Iterator[Record]:
        while True:
            rec = self.get()
            if rec is None:
                return
            yield rec

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        """End the watch (idempotent): undeclare its subscriber and join its thread. What is
        still in its ring is dropped: :meth:`drain` first to deliver it."""
        if self._closed:
            return
        self._closed = True
        self._on_close(self)
        for ent in self._undeclare:
            undeclare(ent, f"watch {self._name}")
        if self._queue is not None:
            self._queue.put(_STOP)
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)

    def drain(self, timeout: float) -> bool:
        """Wait, at most ``timeout`` s, until what Zenoh has handed to this watch (its ring)
        is delivered: its thread has waited on an empty ring for ``DRAIN_SETTLE`` s. A node
        that stops drains its watches before closing them, so that it keeps the records that
        had arrived. Whether it settled."""
        deadline = time.monotonic() + timeout
        taken, since = self._taken, time.monotonic()
        while self._thread is not None and self._thread.is_alive() and not self._closed:
            now = time.monotonic()
            if self._taken != taken or not self._waiting:
                taken, since = self._taken, now
            elif now - since >= DRAIN_SETTLE:
                return True
            if now >= deadline:
                return False
            time.sleep(DRAIN_SETTLE / 5)
        return self._closed

    def __enter__(self) -> Watch:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def add_to_ledger(ledger: dict[str, dict[str, list[Any]]], w: Watch) -> None:
    """Add what ``w`` delivered to ``ledger`` ({key expression: {key: [channel, records]}})."""
    if not w._deliver:
        return
    into = ledger.setdefault(w.keyexpr, {})
    for key, (ch, n) in w.ledger().items():
        into[key] = [ch, into.get(key, [ch, 0])[1] + n]


#: ``(received per channel, overflow, gaps, out_of_order, duplicates)`` over some watches
WatchTotals = tuple[list[int], int, int, int, int]


def watch_totals(watches: list[Watch], gone: WatchTotals | None = None) -> WatchTotals:
    """The counters of ``watches`` summed, plus ``gone`` (the totals of closed watches)."""
    recv = list(gone[0]) if gone is not None else [0] * CHANNEL_COUNT
    overflow, gaps, ooo, dups = gone[1:] if gone is not None else (0, 0, 0, 0)
    for w in watches:
        for n in range(CHANNEL_COUNT):
            recv[n] += w.received[n]
        overflow += w.overflow
        gaps += w.gaps
        ooo += w.out_of_order
        dups += w.duplicates
    return recv, overflow, gaps, ooo, dups
