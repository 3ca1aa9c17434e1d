"""Gap repair of CONTROL slots: a watch that sees a slot's seq jump asks the writer for the
records in between, before it delivers the one that revealed the gap.

Zenoh's own recovery (the AdvancedSubscriber's heartbeat and history queries,
:mod:`blackboard.qos`) covers most losses. It needs a route to the writer's cache, and it gives
up when there is none: the subscriber reports the samples as missed and moves on. Over the
``blackouts`` link profile, with the vehicles behind on-board Zenoh routers, a reset link left
the mission router without the vehicle's queryables and tokens for seconds. That lost 11-23 of
Marvin's fire-sensor readings in 3 launches of 12. The on-board router is now a gateway client
(deploy/zenoh/uav-router.json5), and this repair stays as the blackboard's own guarantee
(docs/blackboard.md, "Gap repair").

The writer keeps its last :data:`HISTORY_RECORDS` records of each CONTROL slot
(:class:`blackboard.writer.Slot`); its :class:`~blackboard.serve.Server` answers a query on
the slot's key with the selector parameters of :func:`history_parameters` from that history.
:class:`Repairer` asks, with retries until :data:`REPAIR_FOR_S`. It does not wait for the writer's
liveliness: right after a reset its token can lag seconds behind its records (measured).
Replies take the receive path of every record (identity, validators, replica). So a forged
reply is refused like a forged sample.

A gap no later record reveals (the last records before a link went down, a slot written once)
is found when its writer comes back: :class:`Resync` asks a node that left and rejoined for the
current records of the slots each repairing watch covers, and the watch repairs up to them.
The last record of a burst whose writer never left is found from its writer's heads
(:mod:`blackboard.heads`, :meth:`Resync.catch_up`). A watch's first record of a slot brings
those before it that Zenoh's late-joiner history should have brought (``prev`` ``None`` in
:meth:`Repairer.__call__`). No Zenoh entity is declared here.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import zenoh

from blackboard.record import Record

log = logging.getLogger("blackboard")

#: records of each CONTROL slot a writer keeps for repairs (a gap of 12 records was measured)
HISTORY_RECORDS = 256
#: how long (s) a watch keeps asking for a gap's records before it counts them as gaps
REPAIR_FOR_S = 5.0
#: the timeout (s) of one repair query
QUERY_TIMEOUT_S = 1.0
#: the pause (s) between two repair queries of one gap
RETRY_PAUSE_S = 0.25
#: records before its first one a watch asks of a CONTROL slot's writer (the cache that Zenoh's
#: late-joiner history asks for, blackboard.qos; counted back from the writer's last record)
LATE_JOIN_RECORDS = 64
#: selector parameters of a history query: first and last seq wanted, writer incarnation, and
#: (optional) only records among the writer's last this many of the slot
SINCE, UNTIL, INCARNATION, RECENT = "_bb_since", "_bb_until", "_bb_inc", "_bb_recent"
#: selector parameter of a resync query: only this node's CONTROL slots answer
CONTROL_OF = "_bb_control_of"


def history_parameters(since: int, until: int, incarnation: int, recent: int | None = None) -> str:
    """The selector parameters asking a writer for its records ``since..until`` (inclusive),
    of those among its last ``recent`` records of the slot if given.

    Examples
    --------
    >>> history_parameters(21, 32, 7)
    '_bb_since=21;_bb_until=32;_bb_inc=7'
    >>> parse_history(zenoh.Parameters(history_parameters(21, 32, 7)))
    (21, 32, 7, None)
    >>> parse_history(zenoh.Parameters(history_parameters(1, 4, 7, recent=64)))
    (1, 4, 7, 64)
    """
    params = f"{SINCE}={since};{UNTIL}={until};{INCARNATION}={incarnation}"
    return params if recent is None else f"{params};{RECENT}={recent}"


def parse_history(params: zenoh.Parameters) -> tuple[int, int, int, int | None] | None:
    """``(since, until, incarnation, recent)`` of a history query, or ``None`` for any other
    query (no such parameters, or values that are not integers: a malformed query gets no
    history).

    Examples
    --------
    >>> parse_history(zenoh.Parameters("")) is None
    True
    >>> parse_history(zenoh.Parameters("_bb_since=x;_bb_until=3;_bb_inc=1")) is None
    True
    >>> parse_history(zenoh.Parameters("_bb_since=1;_bb_until=3;_bb_inc=1;_bb_recent=0")) is None
    True
    """
    raw = (params.get(SINCE), params.get(UNTIL), params.get(INCARNATION))
    if any(v is None for v in raw):
        return None
    try:
        since, until, inc = (int(v) for v in raw)  # type: ignore[arg-type]
        recent = params.get(RECENT)
        recent = None if recent is None else int(recent)
    except ValueError:
        return None
    if not 0 < since <= until or (recent is not None and recent < 1):
        return None
    return since, until, inc, recent


class Repairer:
    """Fetches the records of a CONTROL gap from their writer.

    Parameters
    ----------
    session : the node's Zenoh session.
    prefix : the mission prefix of every key (``comets/<mission>/``).
    accept : the node's receive path (:meth:`blackboard.receive.Receiver.accept`).
    closed : whether the node is closing (a repair in progress stops).
    """

    def __init__(
        self,
        session: zenoh.Session,
        prefix: str,
        accept: Callable[[Any, str | None, str | None], Sequence[Record] | None],
        closed: Callable[[], bool],
    ) -> None:
        self._session = session
        self._prefix = prefix
        self._accept = accept
        self._closed = closed
        self.queries = 0  # repair queries sent
        self.repaired = 0  # records they brought back

    def __call__(self, prev: Record | None, nxt: Record) -> list[Record]:
        """The records of ``nxt``'s writer incarnation on ``nxt.key`` with a seq strictly
        between ``prev.seq`` and ``nxt.seq`` that its writer still holds, in seq order.

        With ``prev`` ``None`` (``nxt`` is the first record of the slot a watch sees), those
        before ``nxt`` among the writer's last :data:`LATE_JOIN_RECORDS` of the slot: what
        Zenoh's late-joiner history asks for, and misses when the watch starts while the
        writer writes (measured: a task written 0.5 s before an AIIP started never reached
        it). One query then, no retries: there may well be nothing to fetch."""
        late = prev is None
        first = max(1, nxt.seq - LATE_JOIN_RECORDS) if late else prev.seq + 1
        want = set(range(first, nxt.seq))
        recent = LATE_JOIN_RECORDS if late else None
        got: dict[int, Record] = {}
        deadline = time.monotonic() + REPAIR_FOR_S
        while want and not self._closed():
            # no liveliness check: the record that showed the gap has just come from the
            # writer, while its token can lag seconds behind after a reset link (measured)
            for rec in self._ask(nxt, min(want), max(want), recent):
                if rec.seq in want:
                    want.discard(rec.seq)
                    got[rec.seq] = rec
            if late or not want or time.monotonic() + RETRY_PAUSE_S >= deadline:
                break
            time.sleep(RETRY_PAUSE_S)
        self.repaired += len(got)
        if want and not late:
            log.info(
                "blackboard: %d record(s) of %s on %r could not be repaired",
                len(want),
                nxt.writer,
                nxt.key,
            )
        return [got[s] for s in sorted(got)]

    def current(self, keyexpr: str, writer: str) -> list[Record]:
        """The current records of ``writer``'s CONTROL slots matching ``keyexpr`` (only that
        node answers, with only those slots: no frame crosses a link for a resync)."""
        selector = zenoh.Selector(self._prefix + keyexpr, f"{CONTROL_OF}={writer}")
        return [r for r in self._get(selector, None) if r.writer == writer]

    def _ask(self, nxt: Record, since: int, until: int, recent: int | None) -> list[Record]:
        params = history_parameters(since, until, nxt.incarnation, recent)
        recs = self._get(zenoh.Selector(self._prefix + nxt.key, params), nxt.key)
        return [r for r in recs if r.writer == nxt.writer and r.incarnation == nxt.incarnation]

    def _get(self, selector: zenoh.Selector, key: str | None) -> list[Record]:
        """The accepted records of every reply to ``selector`` (none if the query fails: the
        session is closing, and the gap stays a gap)."""
        self.queries += 1
        out: list[Record] = []
        try:
            replies = self._session.get(
                selector,
                target=zenoh.QueryTarget.ALL,
                # every record: the default consolidation keeps one reply per key
                consolidation=zenoh.ConsolidationMode.NONE,
                timeout=QUERY_TIMEOUT_S,
            )
            for reply in replies:
                if reply.ok is None:
                    continue
                replier = getattr(reply.replier_id, "zid", None)
                recs = self._accept(reply.ok, key, None if replier is None else str(replier))
                out.extend(recs or ())
        except zenoh.ZError as exc:
            log.debug("blackboard: query %s failed: %s", selector, exc)
        return out


class Resync:
    """After a node rejoins, each repairing watch catches up on that node's slots.

    A node seen to leave and then to join again (a link reset, a partition healed) is handed,
    from the membership thread, to :meth:`rejoined`; this class's own thread asks it for the
    current records of each watch's slots (:meth:`Repairer.current`) and offers them to the
    watch (:meth:`blackboard.watches.Watch.resync`), which repairs the gap before each one.

    Parameters
    ----------
    repairer : the node's :class:`Repairer`.
    watches : the node's watches that repair gaps, at the time of the call.
    """

    def __init__(self, repairer: Repairer, watches: Callable[[], Iterable[Any]]) -> None:
        self._repairer = repairer
        self._watches = watches
        self._left: set[str] = set()
        # a rejoined node (all of each watch's slots), or a writer and the (watch, key) pairs
        # its heads showed behind (blackboard.heads)
        self._todo: queue.SimpleQueue[tuple[str, list[tuple[Any, str]] | None] | None] = (
            queue.SimpleQueue()
        )
        self._pending: set[tuple[str, str]] = set()  # (writer, key) catch-ups queued
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self.resyncs = 0  # rejoins caught up on
        self.catch_ups = 0  # slots asked for after their writer's heads showed a watch behind

    def on_member(self, event: str, node: str) -> None:
        """A membership event (``on_nodes`` callback): remember leaves, act on rejoins."""
        with self._lock:
            if event == "leave":
                self._left.add(node)
                return
            if node not in self._left:
                return  # a first join: the watch's initial values cover it
            self._left.discard(node)
            self._start()
        self._todo.put((node, None))

    def catch_up(self, writer: str, behind: list[tuple[Any, str]]) -> None:
        """Have each ``(watch, key)`` of ``behind`` catch up on ``writer``'s current record of
        ``key`` (its heads said the watch is behind; a pair already queued is not asked twice)."""
        with self._lock:
            fresh = [(w, k) for w, k in behind if (writer, k) not in self._pending]
            if not fresh:
                return
            self._pending.update((writer, k) for _, k in fresh)
            self._start()
        self._todo.put((writer, fresh))

    def _start(self) -> None:
        if self._thread is None:  # (called with the lock held)
            self._thread = threading.Thread(target=self._run, name="bb-resync", daemon=True)
            self._thread.start()

    def _run(self) -> None:
        while (job := self._todo.get()) is not None:
            node, pairs = job
            try:
                if pairs is None:
                    for w in list(self._watches()):
                        self._offer(w, self._repairer.current(w.keyexpr, node))
                    self.resyncs += 1
                    continue
                with self._lock:
                    self._pending.difference_update((node, k) for _, k in pairs)
                for w, key in pairs:
                    self._offer(w, self._repairer.current(key, node))
                    self.catch_ups += 1
            except Exception:  # noqa: BLE001 - one failed catch-up must not end the others
                log.exception("blackboard: catching up on %s failed", node)

    @staticmethod
    def _offer(watch: Any, recs: list[Record]) -> None:
        for rec in sorted(recs, key=lambda r: (r.key, r.seq)):
            watch.resync(rec)

    def close(self) -> None:
        if self._thread is not None:
            self._todo.put(None)
