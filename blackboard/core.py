"""The blackboard: slots under ``comets/<mission>/`` with local replicas, on Zenoh (paper §2.3).

BBCS is "a master-less distributed shared memory kept coherent by a real-time-aware protocol".
Here each node owns a Zenoh session; a slot is a key; its single writer publishes records through
an AdvancedPublisher (cache for late joiners and gap recovery); readers keep a replica of the
slots they watch, fed by AdvancedSubscribers. :class:`Blackboard` is the facade that wires the
rooms doing the work (writer, ownership, membership, identity, receive, replica, watches,
repair, serve); docs/blackboard.md ("Inside") lists them and follows a record from ``write``
to a callback.
"""

from __future__ import annotations

import logging
import secrets
import threading
from collections.abc import Callable, Sequence
from typing import Any

import zenoh

from blackboard.channel import CHANNEL_COUNT, Channel
from blackboard.config import build_config
from blackboard.errors import BlackboardError, RecordError, SecondWriterError
from blackboard.heads import HeadsAnnouncer, HeadsListener
from blackboard.identity import Authenticate, Identities, KeyWriters
from blackboard.keys import check_chunk, check_key, mission_prefix
from blackboard.lifecycle import close_at_exit, undeclare
from blackboard.membership import Membership
from blackboard.ownership import Ownership
from blackboard.qos import QOS, declare_publisher, declare_watch_subscriber
from blackboard.receive import Receiver
from blackboard.record import Record
from blackboard.rejections import Rejections
from blackboard.repair import Repairer, Resync
from blackboard.replica import Replica
from blackboard.serve import Server
from blackboard.validators import Check, Validators
from blackboard.values import DEFAULT_LIMITS, Limits, validate_value
from blackboard.watches import Watch, add_to_ledger, watch_totals
from blackboard.writer import Batching, Slot, Writer

__all__ = ["Blackboard", "BlackboardError", "Record", "RecordError", "SecondWriterError", "Watch"]

DEFAULT_BATCHING = Batching()
#: the ring of a watch that only replicates (it delivers to no callback)
REPLICATE_RING = 256

log = logging.getLogger("blackboard")


class Blackboard:
    """One node's view of the mission blackboard. Open with :meth:`open`."""

    def __init__(
        self,
        mission: str,
        node: str,
        mode: str = "peer",
        connect: str | tuple[str, ...] | list[str] | None = (),
        listen: str | tuple[str, ...] | list[str] | None = (),
        config_file: str | None = None,
        *,
        max_future: float = 1.0,
        limits: Limits = DEFAULT_LIMITS,
        announce: bool = True,
        claim_timeout: float = 1.0,
        batching: Batching = DEFAULT_BATCHING,
        authenticate: Authenticate | None = None,
        key_writers: KeyWriters | None = None,
        lossless: bool = False,
    ) -> None:
        self.mission = check_chunk(mission, "mission")
        self.node = check_chunk(node, "node")
        self.mode = mode
        self.max_future = float(max_future)
        self.limits = limits
        self.claim_timeout = float(claim_timeout)
        self.lossless = bool(lossless)
        self.prefix = mission_prefix(mission)
        conf, self.listen = build_config(mode, connect, listen, config_file)
        self.connect = tuple(connect) if not isinstance(connect, str) else (connect,)
        self._session = zenoh.open(conf)
        close_at_exit(self)
        self._closed = False
        self._slots: dict[str, Slot] = {}
        self._watches: list[Watch] = []
        self._watch_lock = threading.Lock()
        self._covered: set[str] = set()
        self._gone = watch_totals([])  # the counters of closed watches (receive, gaps, ...)
        self._ledger_gone: dict[str, dict[str, list[Any]]] = {}  # deliveries of closed watches
        self._missed = 0
        self._claim_lock = threading.Lock()
        self._incarnation = secrets.randbits(63)
        self._born = self._now()

        self._members = Membership(self._session, self.prefix, self.node, announce=announce)
        self._identities = Identities(
            self._session, self.prefix, self.node, self._incarnation, authenticate=authenticate
        )
        self._ownership = Ownership(
            self._session,
            self.prefix,
            self.node,
            claim_timeout=self.claim_timeout,
            max_future=self.max_future,
            alive=self._alive,
            held=self._held,
        )
        self._lost = self._ownership.lost  # read on the write hot path
        self._replica = Replica(self._ownership.may_take_over, self._alive, limits.max_slots)
        self._rejections = Rejections(self.node)
        self._validators = Validators(self.prefix)
        self._receiver = Receiver(
            self.prefix,
            limits,
            self.max_future,
            self._replica,
            self._validators,
            self._rejections,
            self._identities.check,
            self._forgotten,
            key_writers,
        )
        self._records = self._replica.records
        self._repairer = Repairer(
            self._session,
            self.prefix,
            self._receiver.accept,
            closed=lambda: self._closed,
        )
        self._writer = Writer(
            self.node,
            self._incarnation,
            self._born,
            self._session.new_timestamp,
            self._records,
            limits,
            batching,
        )
        self._server = Server(
            self._session, self.prefix, self.node, self._slots, self._writer, self.stats
        )
        self._resync = Resync(self._repairer, self._repairing_watches)
        self._members.on_nodes(self._resync.on_member)
        self._heads = HeadsAnnouncer(
            self._session, self.prefix, self.node, self._incarnation, self._born, self._slots
        )
        self._heads_in = HeadsListener(
            self._session,
            self.prefix,
            self.node,
            self._identities.check,
            self._repairing_watches,
            self._resync.catch_up,
            self._rejections,
        )

    @classmethod
    def open(
        cls,
        mission: str,
        node: str,
        mode: str = "peer",
        connect: str | tuple[str, ...] | list[str] | None = (),
        listen: str | tuple[str, ...] | list[str] | None = (),
        config_file: str | None = None,
        **kwargs: Any,
    ) -> Blackboard:
        """Open a blackboard node for ``mission`` named ``node``.

        ``mode`` is ``"peer"`` (embedded; listens on a free loopback port unless ``listen`` is
        given), ``"client"`` (of the router(s) in ``connect``) or ``"router"``. Multicast
        scouting is off; ``config_file`` (Zenoh json5) overrides the defaults. Keyword options:
        ``max_future`` (s, default 1.0), ``limits`` (:class:`~blackboard.codec.Limits`),
        ``announce`` (hold a node liveliness token, default true), ``claim_timeout`` (s),
        ``batching`` (:class:`~blackboard.writer.Batching`; ``NO_BATCHING`` sends every
        record alone), ``authenticate`` (a :data:`~blackboard.identity.Authenticate` hook: the
        node name an authenticated session speaks for; records of another writer from it are
        refused as ``impersonation``), ``key_writers`` (a :data:`~blackboard.identity.KeyWriters`
        hook: the writers allowed on a key; records of any other are refused as
        ``impersonation``), ``lossless`` (a full queue blocks the writer on every channel
        instead of dropping telemetry and bulk samples: for lockstep simulations, which must
        reproduce whatever the machine's load; default false).
        """
        return cls(mission, node, mode, connect, listen, config_file, **kwargs)

    def __enter__(self) -> Blackboard:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Blackboard(mission={self.mission!r}, node={self.node!r}, mode={self.mode!r})"

    @property
    def incarnation(self) -> int:
        """This node's incarnation: a random number of this run, in every record it writes
        (a restarted node's records are told from its predecessor's by it)."""
        return self._incarnation

    @property
    def session(self) -> zenoh.Session:
        """The underlying Zenoh session (for tools and tests; nodes should not need it)."""
        return self._session

    def _now(self) -> float:
        return self._session.new_timestamp().get_time_as_ntp64().as_secs_f64()

    def _alive(self, node: str) -> bool:
        """Whether ``node`` is alive: a member, or a writer holding its identity token."""
        return self._members.alive(node) or self._identities.alive(node)

    def _held(self, key: str) -> Record | None:
        return self._records.get(key)

    # ------------------------------------------------------------------ write
    def write(self, key: str, value: Any, channel: Channel = Channel.CONTROL) -> int:
        """Publish ``value`` to slot ``key`` (relative to ``comets/<mission>/``); return its seq.

        The first write claims the slot; :class:`SecondWriterError` if another live node owns
        it. :class:`~blackboard.codec.RecordError` (a ``ValueError``) if the value is invalid.
        The local replica has the record at once. It leaves at once too, unless it is part of a
        burst: then it travels in a batch that leaves within ``batching.delay`` (see
        :mod:`blackboard.writer`; :meth:`flush` sends it now).
        """
        slot = self._slots.get(key)
        if slot is None or slot.channel is not channel or self._lost or self._closed:
            slot = self._write_slot(key, value, channel)
        return slot.send(value)

    def write_many(
        self, key: str, values: Sequence[Any], channel: Channel = Channel.CONTROL
    ) -> list[int]:
        """Publish ``values`` to slot ``key`` in this order as one burst; their seqs.

        Like :meth:`write` for each value, but they travel together, as one batch (one sample)
        unless the batching limits split it (:meth:`blackboard.writer.Writer.send_burst`). A
        router's per-source rate limit counts samples: what a node produces in bursts (a
        vehicle's poses of one simulated step) passes it whole this way.
        """
        values = list(values)
        if not values:
            return []
        slot = self._slots.get(key)
        if slot is None or slot.channel is not channel or self._lost or self._closed:
            slot = self._write_slot(key, values[0], channel)
        return self._writer.send_burst(slot, values)

    def claim(self, key: str, channel: Channel = Channel.CONTROL) -> None:
        """Take slot ``key`` on ``channel`` now, before its first record is written.

        A reader's watch sees a new writer some milliseconds after its publisher appears and
        asks the writer's cache meanwhile; on the classes without recovery (telemetry, bulk)
        records sent in that window can be lost (measured: 600 bulk records of 60 kB written at
        once by a new reliable writer, and a watch lost 1 to 37 of them in 3 runs of 5; none in
        5 runs once the slot had been claimed half a second before). A node that must lose
        nothing, a lockstep one, claims its slots when it starts. :class:`SecondWriterError`
        as :meth:`write`; ``ValueError`` if the slot is this node's on another channel.
        """
        if self._closed:
            raise BlackboardError(f"blackboard {self.node!r} is closed: cannot claim {key!r}")
        channel = Channel(channel)
        self._checked(self._slots.get(key) or self._claim(key, channel), channel, "claim")

    def delete(self, key: str) -> int:
        """Delete slot ``key``, which this node writes; the deletion's seq.

        Replicas, late joiners and queries see the slot gone (``read`` gives ``None``; watch
        callbacks are not called for a deletion). A delete by anyone else than the slot's
        writer is refused (``delete``). A later write brings the slot back.
        """
        slot = self._slots.get(key)
        if slot is None or self._closed:
            raise BlackboardError(
                f"node {self.node!r} does not write slot {key!r}: cannot delete it"
            )
        return self._writer.delete(slot)

    def flush(self) -> None:
        """Send this node's pending batch now (it would leave within ``batching.delay``)."""
        self._writer.flush()

    def _write_slot(self, key: str, value: Any, channel: Channel) -> Slot:
        """The slow path of :meth:`write`: first write (claim), wrong channel, lost claim."""
        if self._closed:
            raise BlackboardError(f"blackboard {self.node!r} is closed: cannot write {key!r}")
        channel = Channel(channel)
        slot = self._slots.get(key)
        if slot is None:
            validate_value(value, self.limits)  # do not claim a slot for an invalid value
            slot = self._claim(key, channel)
        return self._checked(slot, channel, "write")

    def _checked(self, slot: Slot, channel: Channel, verb: str) -> Slot:
        """``slot``, if this node may still ``verb`` it on ``channel``. Two nodes that claim
        at once both hold the slot until the earlier claim reaches the later one; from then
        on the later one is refused, a claim as a write."""
        if slot.channel != channel:
            raise ValueError(
                f"slot {slot.key!r} was opened on channel {slot.channel.name}, not {channel.name}"
            )
        lost_to = self._lost.get(slot.key)
        if lost_to is not None:
            raise SecondWriterError(
                f"slot {slot.key!r} is owned by node {lost_to!r}; {verb} refused"
            )
        return slot

    def _claim(self, key: str, channel: Channel) -> Slot:
        check_key(key, pattern=False)
        with self._claim_lock:
            slot = self._slots.get(key)
            if slot is not None:
                return slot
            if self._closed:
                raise BlackboardError("blackboard is closed")
            token = self._ownership.claim(key)
            slot = Slot(key, self.prefix + key, channel)
            slot.token = token
            slot.pub = declare_publisher(self._session, slot.full, channel, lossless=self.lossless)
            self._writer.attach(slot)
            self._replica.own(key, self.node)
            self._slots[key] = slot
            self._covered.add(key)
            return slot

    # ------------------------------------------------------------------ read / watch / query
    def read(self, key: str) -> Record | None:
        """The replica's current record of slot ``key``, or ``None``; never blocks.

        Reading a slot that no watch covers starts replicating it (its current value arrives
        from the writer's cache shortly after); call :meth:`replicate` at start-up to have
        slots ready before the first read.
        """
        rec = self._records.get(key)
        if rec is not None or key in self._covered:
            return rec
        return self._read_miss(key)

    def _read_miss(self, key: str) -> Record | None:
        check_key(key, pattern=False)
        full = zenoh.KeyExpr(self.prefix + key)
        with self._watch_lock:
            covered = any(
                zenoh.KeyExpr(self.prefix + w.keyexpr).includes(full) for w in self._watches
            )
        if not covered:
            self.replicate(key)
        self._covered.add(key)
        return self._records.get(key)

    def replicate(self, keyexpr: str) -> Watch:
        """Keep a replica of the slots matching ``keyexpr`` without a callback."""
        return self._watch(keyexpr, None, REPLICATE_RING, deliver=False)

    def watch(
        self,
        keyexpr: str,
        callback: Callable[[Record], Any] | None = None,
        *,
        maxsize: int | None = None,
        repair: bool | None = None,
    ) -> Watch:
        """Watch slots matching ``keyexpr`` (relative, with ``*``/``**``).

        With ``callback``, it is called with each new :class:`Record` on the watch's own thread;
        without, the returned :class:`Watch` is an iterator. Current values (from the writers'
        caches) arrive first. ``maxsize`` bounds the queue (default 4096).

        ``repair``: a CONTROL record that skips seqs of its slot first has the records in
        between asked of their writer (:mod:`blackboard.repair`). On by default; off by default
        for a watch given its own ``maxsize``, which keeps the freshest records as it asked.
        """
        if repair is None:
            repair = maxsize is None
        bound = maxsize or QOS[Channel.CONTROL].watch_queue
        return self._watch(keyexpr, callback, bound, repair=repair)

    def _watch(
        self,
        keyexpr: str,
        callback: Callable[[Record], Any] | None,
        maxsize: int,
        deliver: bool = True,
        repair: bool = False,
    ) -> Watch:
        check_key(keyexpr, pattern=True)
        if self._closed:
            raise BlackboardError("blackboard is closed")
        w = Watch(
            keyexpr,
            self._receiver.accept,
            callback,
            maxsize,
            deliver=deliver,
            node_closed=lambda: self._closed,
            on_close=self._drop_watch,
            name=f"{self.node}-{keyexpr}",
            repair=self._repairer if repair else None,
        )
        ke = zenoh.KeyExpr(self.prefix + keyexpr)
        prefix = self.prefix
        with self._watch_lock:
            self._watches.append(w)
        # records already in the replica are this watch's starting state
        initial = self._replica.matching(lambda key: ke.intersects(zenoh.KeyExpr(prefix + key)))
        recv, entities = declare_watch_subscriber(
            self._session, prefix + keyexpr, w.maxsize, self._on_miss
        )
        w.start(recv, initial, entities)
        return w

    def _repairing_watches(self) -> list[Watch]:
        with self._watch_lock:
            return [w for w in self._watches if w.repairs]

    def _forgotten(self, keys: list[str]) -> None:
        """The receive path forgot ``keys``: so do the watches."""
        with self._watch_lock:
            watches = list(self._watches)
            self._covered.difference_update(k for k in keys if k not in self._slots)
        for w in watches:
            w.forget(keys)

    def _on_miss(self, miss: Any) -> None:
        self._missed += int(miss.nb)  # one miss listener thread per watch: close enough

    def _drop_watch(self, w: Watch) -> None:
        with self._watch_lock:
            if w in self._watches:
                self._watches.remove(w)
                self._gone = watch_totals([w], self._gone)
                add_to_ledger(self._ledger_gone, w)  # what a closed watch delivered stays
            self._covered = {k for k in self._covered if k in self._slots}

    def query(self, keyexpr: str, timeout: float = 2.0) -> list[Record]:
        """Ask the network for the current values of slots matching ``keyexpr``.

        Writers answer from their last write; replies are validated like any record and
        applied to the local replica. Returns the accepted records, sorted by key.
        """
        check_key(keyexpr, pattern=True)
        out: dict[str, Record] = {}
        replies = self._session.get(
            self.prefix + keyexpr, target=zenoh.QueryTarget.ALL, timeout=timeout
        )
        for reply in replies:
            if reply.ok is None:
                continue
            replier = getattr(reply.replier_id, "zid", None)
            recs = self._receiver.accept(reply.ok, None, None if replier is None else str(replier))
            if recs is not None:
                key = recs[-1].key
                current = self._records.get(key)
                out[key] = current if current is not None else recs[-1]
        return [out[k] for k in sorted(out)]

    def register_validator(self, keyexpr: str, fn: Check) -> None:
        """Also check values of slots matching ``keyexpr`` with ``fn(value)``.

        ``fn`` raises (any exception) to reject a record; its message is the reason's detail,
        e.g. ``bb.register_validator("aiip/*/*/measures", Measures.from_dict)``.
        """
        check_key(keyexpr, pattern=True)
        self._validators.register(keyexpr, fn)

    # ------------------------------------------------------------------ membership
    def nodes(self) -> set[str]:
        """Names of the live nodes of this mission (including this one)."""
        return self._members.nodes()

    def on_nodes(self, callback: Callable[[str, str], Any]) -> None:
        """Call ``callback(event, node)`` with ``"join"``/``"leave"`` on membership changes.

        Nodes already alive are reported as joins at once. Callbacks run on Zenoh's liveliness
        thread: keep them short.
        """
        self._members.on_nodes(callback)

    # ------------------------------------------------------------------ stats / close
    def stats(self) -> dict[str, Any]:
        """Counters: sent/received per channel, rejected per reason, order and gap counts."""
        names = [c.name.lower() for c in Channel]
        sent = [0] * CHANNEL_COUNT
        for slot in list(self._slots.values()):
            sent[slot.channel] += slot.sent
        with self._watch_lock:
            recv, overflow, gaps, ooo, dups = watch_totals(self._watches, self._gone)
        rejected = self._rejections.counts()
        return {
            "node": self.node,
            "mission": self.mission,
            "sent": dict(zip(names, sent, strict=True)),
            "batches": self._writer.batches,
            "received": dict(zip(names, recv, strict=True)),
            "rejected": rejected,
            "rejected_total": sum(rejected.values()),
            "missed": self._missed,
            "restarts": self._replica.restarts,
            "takeovers": self._replica.takeovers,
            "gaps": gaps,
            "repaired": self._repairer.repaired,
            "repair_queries": self._repairer.queries,
            "resyncs": self._resync.resyncs,
            "heads_sent": self._heads.announced,
            "catch_ups": self._resync.catch_ups,
            "out_of_order": ooo,
            "duplicates": dups,
            "watch_overflow": overflow,
            "slots": len(self._replica),
            "nodes": sorted(self._members.nodes()),
        }

    def ledger(self) -> dict[str, Any]:
        """Per-slot counts for delivery accounting (``summary.json``'s ``expected``/``lost``):
        ``written`` = {key: [channel, records this node wrote]}, ``watches`` = {key expression
        of each delivering watch: {key: [channel, records it delivered]}}, ``bytes`` = {key:
        sample payload and attachment bytes this node handed to Zenoh for it}."""
        slots = list(self._slots.values())
        written = {s.key: [s.channel.name.lower(), s.sent] for s in slots if s.sent}
        sizes = {s.key: s.bytes for s in slots if s.sent}
        with self._watch_lock:
            watches = {e: {k: list(v) for k, v in d.items()} for e, d in self._ledger_gone.items()}
            for w in self._watches:
                add_to_ledger(watches, w)
        return {"written": written, "watches": watches, "bytes": sizes}

    def close(self) -> None:
        """Undeclare everything and close the session (idempotent)."""
        if self._closed:
            return
        self._closed = True  # from now on write() raises and membership events are dropped
        self._members.stop()
        self._heads_in.close()
        self._resync.close()
        self._identities.stop()
        self._ownership.stop()
        try:
            self._writer.close()  # a pending batch still leaves
        except Exception:
            log.exception("blackboard %s: last flush failed", self.node)
        for w in list(self._watches):
            w.close()
        for slot in list(self._slots.values()):
            undeclare(slot.pub, f"publisher of {slot.key}")
            undeclare(slot.token, f"claim of {slot.key}")
        self._heads.close()
        self._members.close()
        self._identities.close()
        self._server.close()
        try:
            self._session.close()
        except Exception as exc:  # closing twice (at exit, after the caller did) is harmless
            log.debug("blackboard %s: session close: %s", self.node, exc)
