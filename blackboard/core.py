"""The blackboard: slots under ``comets/<mission>/`` with local replicas, on Zenoh (paper §2.3).

BBCS is "a master-less distributed shared memory kept coherent by a real-time-aware protocol".
Here each node owns a Zenoh session; a slot is a key; its single writer publishes records through
an AdvancedPublisher (cache for late joiners and gap recovery); readers keep a replica of the
slots they watch, fed by AdvancedSubscribers. Consistency rules (see docs/blackboard.md):

* **order** — a record carries ``(writer, incarnation, born, seq, t)``. Within one writer
  incarnation a replica applies a record only if its ``seq`` is larger (so reads never go back in
  time, whatever order the network delivers in); a jump in ``seq`` is a gap, counted.
* **restart vs replay** — a restarted writer has a new random incarnation with a later ``born``
  time: it resets the order. A record from an incarnation older than the one applied is a
  replay and is rejected.
* **one writer per slot** — a writer claims a slot with a liveliness token
  ``@bb/claim/<node>/<t>/<key>``; the first write checks the network for live claims and raises
  :class:`SecondWriterError` if another node holds one; two racing claims are settled by the
  earliest ``(t, node)``. Readers also detect a second writer from the records themselves (a
  different writer id on an owned slot) and reject its records while the owner is alive.
* **clock bound** — a record claiming a time more than ``max_future`` seconds ahead of the local
  clock is rejected (``future_timestamp``): accepting it would make ``age`` negative and hide
  a misconfigured host clock.
* **callbacks** — Zenoh callbacks only decode, validate and update the replica under a lock;
  each watcher has its own bounded queue and thread, so a slow watcher loses its own oldest
  queued records (counted as ``watch_overflow``) instead of stalling any writer.
"""

from __future__ import annotations

import atexit
import logging
import queue
import secrets
import threading
import time
import weakref
from collections.abc import Callable, Iterator
from typing import Any

import msgpack
import zenoh
import zenoh.ext as zext

from blackboard.codec import DEFAULT_LIMITS, Limits, RecordError, SampleDecoder
from blackboard.codec import validate_value as _validate_value
from blackboard.config import build_config
from blackboard.qos import QOS, Channel
from blackboard.record import Record
from blackboard.writer import Batching, Slot, Writer

DEFAULT_BATCHING = Batching()

log = logging.getLogger("blackboard")

_INFRA = "@bb"
_CHANNELS = tuple(Channel)
_PUT = zenoh.SampleKind.PUT
_tuple_new = tuple.__new__
_STOP = object()
_perf = time.perf_counter


_OPEN: weakref.WeakSet = weakref.WeakSet()


def _close_all() -> None:
    # Zenoh's callback threads are not daemons: a session left open at interpreter exit keeps
    # the exit waiting for them forever. Close what is left.
    for bb in list(_OPEN):
        try:
            bb.close()
        except Exception:
            pass


# threading's hook runs before the interpreter joins non-daemon threads; atexit runs after
getattr(threading, "_register_atexit", atexit.register)(_close_all)


class BlackboardError(RuntimeError):
    """A blackboard operation that cannot be carried out."""


class SecondWriterError(BlackboardError):
    """A write to a slot that another live node owns."""


def _check_chunk(name: str, what: str) -> str:
    if not isinstance(name, str) or not name or any(c in name for c in "/*$?#@ "):
        raise ValueError(f"{what} must be a non-empty key chunk without / * $ ? # @, got {name!r}")
    return name


def _check_key(key: str, *, pattern: bool) -> str:
    if not isinstance(key, str) or not key or key.startswith("/") or key.endswith("/"):
        raise ValueError(f"key must be a relative key like 'uav/heliv/pose', got {key!r}")
    for chunk in key.split("/"):
        if not chunk or chunk.startswith("@") or any(c in chunk for c in "$?# "):
            raise ValueError(f"bad key chunk {chunk!r} in {key!r}")
        if not pattern and "*" in chunk:
            raise ValueError(f"a slot key cannot contain wildcards: {key!r}")
    return key


# --------------------------------------------------------------------------------- watchers


class Watch:
    """A watch on a key expression: ``.close()`` ends it; iterable when made without callback.

    Zenoh hands the watch's samples to a bounded ring (Rust side, drop-oldest, never blocks the
    network); the watch's own thread decodes them, updates the shared replica and calls the
    callback (or queues the record for the iterating code, again bounded). A slow watcher thus
    only loses its own oldest records (seen as ``watch_gaps``/``watch_overflow``), it never
    stalls a writer.
    """

    def __init__(
        self,
        bb: Blackboard,
        keyexpr: str,
        callback: Callable[[Record], Any] | None,
        maxsize: int,
        deliver: bool = True,
    ) -> None:
        self._bb = bb
        self.keyexpr = keyexpr
        self._sub_key = bb.prefix + keyexpr
        self._slot_key = "" if "*" in keyexpr else keyexpr  # the one slot it covers, if so
        self._callback = callback
        self._maxsize = max(1, int(maxsize))
        self._deliver = deliver
        self._queue: queue.SimpleQueue | None = (
            queue.SimpleQueue() if callback is None and deliver else None
        )
        self._last: dict[str, Record] = {}
        self._closed = False
        self._errors = 0
        self.received = [0, 0, 0]  # per channel; only the watch thread writes these
        self.overflow = 0
        self.gaps = 0
        self.out_of_order = 0
        self.duplicates = 0
        self._thread: threading.Thread | None = None
        self._sub = None
        self._miss = None
        self._pending: list[Record] = []  # replica records offered before the thread starts

    def _start(self, handler: Any) -> None:
        self._thread = threading.Thread(
            target=self._run,
            args=(handler,),
            name=f"bb-watch-{self._bb.node}-{self.keyexpr}",
            daemon=True,
        )
        self._thread.start()

    # called on the watch thread (and once, under the lock, for the replica's initial state)
    def _offer(self, recs: list[Record]) -> None:
        """Deliver what is new in ``recs``: records of one slot and writer, in increasing seq."""
        first, last = recs[0], recs[-1]
        prev = self._last.get(first.key)
        # the order rules of the replica, applied to this watch's own view
        if prev is not None and prev.writer == first.writer:
            if prev.incarnation == first.incarnation:
                if last.seq <= prev.seq:
                    if last.seq == prev.seq:
                        self.duplicates += 1
                    else:
                        self.out_of_order += 1
                    return
                if first.seq <= prev.seq:
                    recs = [r for r in recs if r.seq > prev.seq]
                    first = recs[0]
                self.gaps += first.seq - prev.seq - 1
            elif first.born <= prev.born:
                return  # a replay of an older incarnation
        self._last[first.key] = last
        self.gaps += last.seq - first.seq + 1 - len(recs)
        if not self._deliver or self._closed:
            return
        if len(recs) > self._maxsize:  # a batch bigger than the watch's bound: freshest wins
            self.overflow += len(recs) - self._maxsize
            recs = recs[-self._maxsize :]
        q = self._queue
        if q is None:
            cb = self._callback
            for rec in recs:
                try:
                    cb(rec)
                except Exception:
                    if self._bb._closed:  # the node closed while the callback ran
                        log.debug("watch callback on %r ended by close", self.keyexpr)
                        return
                    self._errors += 1
                    if self._errors <= 3:
                        log.exception("watch callback on %r failed", self.keyexpr)
            return
        for rec in recs:
            if q.qsize() >= self._maxsize:
                try:
                    q.get_nowait()
                    self.overflow += 1
                except queue.Empty:
                    pass
            q.put(rec)

    def _run(self, handler: Any) -> None:
        recv = handler.recv
        accept = self._bb._accept
        pending, self._pending = self._pending, []
        for rec in pending:
            self._offer([rec])
        while True:
            try:
                sample = recv()
            except Exception:  # the ring is closed: subscriber undeclared or session closed
                break
            try:
                accept(sample, self)
            except Exception:  # never let one record kill the watch
                log.exception("blackboard %s: unexpected error on a sample", self._bb.node)
        if self._queue is not None:
            self._queue.put(_STOP)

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

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._bb._drop_watch(self)
        for ent in (self._miss, self._sub):
            if ent is not None:
                try:
                    ent.undeclare()
                except Exception:  # session already closed
                    pass
        if self._queue is not None:
            self._queue.put(_STOP)
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)

    def __enter__(self) -> Watch:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --------------------------------------------------------------------------------- blackboard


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
    ) -> None:
        self.mission = _check_chunk(mission, "mission")
        self.node = _check_chunk(node, "node")
        self.mode = mode
        self.max_future = float(max_future)
        self.limits = limits
        self.claim_timeout = float(claim_timeout)
        self.prefix = f"comets/{mission}/"
        self._plen = len(self.prefix)
        conf, self.listen = build_config(mode, connect, listen, config_file)
        self.connect = tuple(connect) if not isinstance(connect, str) else (connect,)
        self._session = zenoh.open(conf)
        self._new_timestamp = self._session.new_timestamp
        _OPEN.add(self)
        self._closed = False
        self._lock = threading.RLock()
        self._replica: dict[str, Record] = {}
        self._owner: dict[str, str] = {}
        self._slots: dict[str, Slot] = {}
        self._lost: dict[str, str] = {}
        self._claims: dict[str, dict[str, int]] = {}
        self._watches: list[Watch] = []
        self._covered: set[str] = set()
        self._validators: list[tuple[zenoh.KeyExpr, str, Callable[[Any], Any]]] = []
        self._validator_cache: dict[str, tuple[tuple[str, Callable[[Any], Any]], ...]] = {}
        self._decode = SampleDecoder(limits).decode  # knows each slot's writer prefix
        self._rejected: dict[str, int] = {}
        self._counts = {
            "missed": 0,
            "restarts": 0,
            "takeovers": 0,
        }
        self._received_gone = [0, 0, 0]  # receive counts of closed watches
        self._logged: set[tuple[str, str]] = set()
        self._nodes: set[str] = set()
        self._node_cbs: list[Callable[[str, str], Any]] = []
        self._incarnation = secrets.randbits(63)
        self._born = self._now()
        self._claim_lock = threading.Lock()
        self._writer = Writer(
            self.node,
            self._incarnation,
            self._born,
            self._new_timestamp,
            self._replica,
            limits,
            batching,
        )

        live = self._session.liveliness()
        self._node_sub = live.declare_subscriber(
            f"{self.prefix}{_INFRA}/node/*", self._on_node, history=True
        )
        self._claim_sub = live.declare_subscriber(
            f"{self.prefix}{_INFRA}/claim/**", self._on_claim, history=True
        )
        self._token = None
        if announce:
            self._token = live.declare_token(f"{self.prefix}{_INFRA}/node/{self.node}")
        self._queryable = self._session.declare_queryable(
            f"{self.prefix}**", self._on_query, complete=False
        )
        self._stats_q = self._session.declare_queryable(
            f"{self.prefix}{_INFRA}/stats/{self.node}", self._on_stats_query
        )
        # the current membership, synchronously, so nodes() is meaningful right after open
        try:
            for reply in live.get(f"{self.prefix}{_INFRA}/node/*", timeout=0.5):
                if reply.ok is not None:
                    self._node_event("join", str(reply.ok.key_expr).rsplit("/", 1)[-1])
        except Exception as exc:  # membership still arrives through the subscriber
            log.debug("liveliness get failed: %s", exc)

    # ------------------------------------------------------------------ construction helpers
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
        record alone).
        """
        return cls(mission, node, mode, connect, listen, config_file, **kwargs)

    def __enter__(self) -> Blackboard:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Blackboard(mission={self.mission!r}, node={self.node!r}, mode={self.mode!r})"

    @property
    def session(self) -> zenoh.Session:
        """The underlying Zenoh session (for tools and tests; nodes should not need it)."""
        return self._session

    def _now(self) -> float:
        return self._session.new_timestamp().get_time_as_ntp64().as_secs_f64()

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
            _validate_value(value, self.limits)  # do not claim a slot for an invalid value
            slot = self._claim(key, channel)
        elif slot.channel != channel:
            raise ValueError(
                f"slot {key!r} was opened on channel {slot.channel.name}, not {channel.name}"
            )
        lost_to = self._lost.get(key)
        if lost_to is not None:
            raise SecondWriterError(f"slot {key!r} is owned by node {lost_to!r}; write refused")
        return slot

    def _claim(self, key: str, channel: Channel) -> Slot:
        _check_key(key, pattern=False)
        with self._claim_lock:
            slot = self._slots.get(key)
            if slot is not None:
                return slot
            if self._closed:
                raise BlackboardError("blackboard is closed")
            others: set[str] = set()
            try:
                replies = self._session.liveliness().get(
                    f"{self.prefix}{_INFRA}/claim/*/*/{key}", timeout=self.claim_timeout
                )
                for reply in replies:
                    if reply.ok is not None:
                        node = self._parse_claim(str(reply.ok.key_expr))[0]
                        if node != self.node:
                            others.add(node)
            except zenoh.ZError as exc:
                log.debug("claim query for %s failed: %s", key, exc)
            with self._lock:
                others.update(n for n in self._claims.get(key, {}) if n != self.node)
                held = self._replica.get(key)
                if held is not None and held.writer != self.node and held.writer in self._nodes:
                    others.add(held.writer)
            if others:
                raise SecondWriterError(
                    f"slot {key!r} is already written by node {sorted(others)[0]!r}; "
                    f"node {self.node!r} may not write it"
                )
            slot = Slot(key, self.prefix + key, channel)
            qos = QOS[channel]
            slot.claim_t = time.time_ns()
            slot.token = self._session.liveliness().declare_token(
                f"{self.prefix}{_INFRA}/claim/{self.node}/{slot.claim_t}/{key}"
            )
            miss = (
                zext.MissDetectionConfig(heartbeat=None, sporadic_heartbeat=qos.heartbeat)
                if qos.heartbeat
                else None
            )
            slot.pub = zext.declare_advanced_publisher(
                self._session,
                slot.full,
                congestion_control=qos.congestion,
                priority=qos.priority,
                express=qos.express,
                reliability=qos.reliability,
                cache=zext.CacheConfig(max_samples=qos.cache_samples),
                sample_miss_detection=miss,
                publisher_detection=True,
            )
            self._writer.attach(slot)
            with self._lock:
                self._owner[key] = self.node
            self._slots[key] = slot
            self._covered.add(key)
            return slot

    def _parse_claim(self, full: str) -> tuple[str, int, str]:
        rest = full[self._plen + len(_INFRA) + len("/claim/") :]
        node, t, key = rest.split("/", 2)
        return node, int(t), key

    # ------------------------------------------------------------------ read / watch / query
    def read(self, key: str) -> Record | None:
        """The replica's current record of slot ``key``, or ``None``; never blocks.

        Reading a slot that no watch covers starts replicating it (its current value arrives
        from the writer's cache shortly after); call :meth:`replicate` at start-up to have
        slots ready before the first read.
        """
        rec = self._replica.get(key)
        if rec is not None or key in self._covered:
            return rec
        return self._read_miss(key)

    def _read_miss(self, key: str) -> Record | None:
        _check_key(key, pattern=False)
        full = zenoh.KeyExpr(self.prefix + key)
        with self._lock:
            covered = any(zenoh.KeyExpr(w._sub_key).includes(full) for w in self._watches)
        if not covered:
            self.replicate(key)
        self._covered.add(key)
        return self._replica.get(key)

    def replicate(self, keyexpr: str) -> Watch:
        """Keep a replica of the slots matching ``keyexpr`` without a callback."""
        return self._watch(keyexpr, None, 0, deliver=False)

    def watch(
        self,
        keyexpr: str,
        callback: Callable[[Record], Any] | None = None,
        *,
        maxsize: int | None = None,
    ) -> Watch:
        """Watch slots matching ``keyexpr`` (relative, with ``*``/``**``).

        With ``callback``, it is called with each new :class:`Record` on the watch's own thread;
        without, the returned :class:`Watch` is an iterator. Current values (from the writers'
        caches) arrive first. ``maxsize`` bounds the queue (default 4096).
        """
        return self._watch(keyexpr, callback, maxsize or QOS[Channel.CONTROL].watch_queue)

    def _watch(
        self,
        keyexpr: str,
        callback: Callable[[Record], Any] | None,
        maxsize: int,
        deliver: bool = True,
    ) -> Watch:
        _check_key(keyexpr, pattern=True)
        if self._closed:
            raise BlackboardError("blackboard is closed")
        w = Watch(self, keyexpr, callback, maxsize, deliver)
        with self._lock:
            self._watches.append(w)
            # records already in the replica are this watch's starting state
            ke = zenoh.KeyExpr(w._sub_key)
            for rec in list(self._replica.values()):
                if ke.intersects(zenoh.KeyExpr(self.prefix + rec.key)):
                    w._pending.append(rec)

        def on_miss(miss: Any) -> None:
            with self._lock:
                self._counts["missed"] += int(miss.nb)

        w._sub = zext.declare_advanced_subscriber(
            self._session,
            w._sub_key,
            zenoh.handlers.RingChannel(w._maxsize if deliver else 256),
            history=zext.HistoryConfig(detect_late_publishers=True, max_samples=1),
            recovery=zext.RecoveryConfig(periodic_queries=None, heartbeat=True),
        )
        try:
            w._miss = w._sub.sample_miss_listener(on_miss)
        except Exception as exc:  # miss listener is an extra, never fatal
            log.debug("no sample miss listener: %s", exc)
        w._start(w._sub.handler)
        return w

    def _drop_watch(self, w: Watch) -> None:
        with self._lock:
            if w in self._watches:
                self._watches.remove(w)
                for n in range(3):
                    self._received_gone[n] += w.received[n]
            self._covered = {k for k in self._covered if k in self._slots}

    def query(self, keyexpr: str, timeout: float = 2.0) -> list[Record]:
        """Ask the network for the current values of slots matching ``keyexpr``.

        Writers answer from their last write; replies are validated like any record and
        applied to the local replica. Returns the accepted records, sorted by key.
        """
        _check_key(keyexpr, pattern=True)
        out: dict[str, Record] = {}
        replies = self._session.get(
            self.prefix + keyexpr, target=zenoh.QueryTarget.ALL, timeout=timeout
        )
        for reply in replies:
            sample = reply.ok
            if sample is None:
                continue
            rec = self._accept(sample)
            if rec is not None:
                current = self._replica.get(rec.key)
                out[rec.key] = current if current is not None else rec
        return [out[k] for k in sorted(out)]

    # ------------------------------------------------------------------ validators
    def register_validator(self, keyexpr: str, fn: Callable[[Any], Any]) -> None:
        """Also check values of slots matching ``keyexpr`` with ``fn(value)``.

        ``fn`` raises (any exception) to reject a record; its message is the reason's detail,
        e.g. ``bb.register_validator("aiip/*/*/measures", Measures.from_dict)``.
        """
        _check_key(keyexpr, pattern=True)
        with self._lock:
            self._validators.append((zenoh.KeyExpr(self.prefix + keyexpr), keyexpr, fn))
            self._validator_cache.clear()

    def _validators_for(self, key: str) -> tuple[tuple[str, Callable[[Any], Any]], ...]:
        found = self._validator_cache.get(key)
        if found is None:
            full = zenoh.KeyExpr(self.prefix + key)
            with self._lock:
                found = tuple((k, fn) for ke, k, fn in self._validators if ke.intersects(full))
                self._validator_cache[key] = found
        return found

    # ------------------------------------------------------------------ receive path
    def _reject(self, reason: str, detail: str, writer: str, key: str) -> None:
        with self._lock:
            self._rejected[reason] = self._rejected.get(reason, 0) + 1
            first = (writer, reason) not in self._logged
            if first:
                self._logged.add((writer, reason))
        if first:
            log.warning(
                "node %s rejected a record on %s from %s (%s): %s; further ones from this "
                "writer for this reason are only counted",
                self.node,
                key,
                writer,
                reason,
                detail,
            )

    def _accept(self, sample: zenoh.Sample, w: Watch | None = None) -> Record | None:
        """Decode, validate and apply one sample (a record or a batch of one writer's records).

        The records go to the replica under one lock, then to the watch ``w`` (which applies
        its own order). Returns the newest record accepted, or ``None``.
        """
        data = sample.payload.to_bytes()
        if not data and sample.kind != _PUT:  # a delete has no payload; no record is empty
            return None
        # a watch on one slot knows the key without asking (each getter costs on the hot path)
        key = w._slot_key if w is not None and w._slot_key else str(sample.key_expr)[self._plen :]
        att = sample.attachment
        try:
            writer, inc, born, ch, entries, bad = self._decode(
                key, data, None if att is None else att.to_bytes()
            )
        except RecordError as exc:
            self._reject(exc.reason, exc.detail, f"unknown writer ({key})", key)
            return None
        if bad:
            for exc in bad:
                self._reject(exc.reason, exc.detail, writer, key)
            if not entries:
                return None
        if entries[-1][1] > time.time() + self.max_future:
            entries = self._drop_future(entries, writer, key)
        validators = self._validator_cache.get(key)
        if validators is None:
            validators = self._validators_for(key)
        if validators:
            entries = [e for e in entries if self._validate(validators, e[2], writer, key)]
            if not entries:
                return None
        chan = _CHANNELS[ch]
        # tuple.__new__ skips the named tuple's Python-level __new__ (hot path)
        if len(entries) == 1:
            seq, ts, value = entries[0]
            newest = _tuple_new(Record, (key, value, writer, seq, ts, chan, inc, born))
            recs: Any = (newest,)
        else:
            recs = [
                _tuple_new(Record, (key, value, writer, seq, ts, chan, inc, born))
                for seq, ts, value in entries
            ]
            newest = recs[-1]  # a sample's entries are in increasing seq (checked on decode)
        refused = None
        with self._lock:
            owner = self._owner.get(key)
            if owner != writer:
                if owner is None:
                    self._owner[key] = writer
                elif self._may_take_over(key, owner, writer):
                    self._owner[key] = writer
                    self._counts["takeovers"] += 1
                else:
                    refused = f"slot {key!r} is owned by {owner!r}; records from {writer!r} refused"
            if refused is None:
                prev = self._replica.get(key)
                if prev is None or prev.writer != writer:
                    self._replica[key] = newest
                elif prev.incarnation == inc:
                    if newest.seq > prev.seq:
                        self._replica[key] = newest
                elif born > prev.born:
                    self._replica[key] = newest
                    self._counts["restarts"] += 1
                else:
                    refused = ""
        if refused is not None:
            if refused:
                self._reject("second_writer", refused, writer, key)
            else:
                self._reject(
                    "replay",
                    f"record of an older incarnation of {writer!r} (seq {newest.seq})",
                    writer,
                    key,
                )
            return None
        if w is not None:
            w.received[ch] += len(recs)
            w._offer(recs)
        return newest

    def _drop_future(self, entries: list, writer: str, key: str) -> list:
        """The entries whose timestamps are within ``max_future`` (the others are rejected)."""
        now = time.time()
        keep = []
        for e in entries:
            if e[1] > now + self.max_future:
                self._reject(
                    "future_timestamp",
                    f"timestamp {e[1] - now:.3f} s ahead (bound {self.max_future} s)",
                    writer,
                    key,
                )
            else:
                keep.append(e)
        return keep

    def _validate(
        self,
        validators: tuple[tuple[str, Callable[[Any], Any]], ...],
        value: Any,
        writer: str,
        key: str,
    ) -> bool:
        for vkey, fn in validators:
            try:
                fn(value)
            except Exception as exc:
                self._reject("validator", f"{vkey}: {exc}", writer, key)
                return False
        return True

    def _may_take_over(self, key: str, owner: str, writer: str) -> bool:
        """Whether ``writer`` may replace ``owner`` on ``key`` (called under the lock)."""
        if owner == self.node:
            return False
        if owner not in self._nodes:
            return True  # the owner is gone: a new writer (or its restart) takes the slot
        claims = self._claims.get(key, {})
        if writer in claims and owner in claims:
            return (claims[writer], writer) < (claims[owner], owner)
        return False

    def _on_query(self, query: zenoh.Query) -> None:
        try:
            ke = query.key_expr
            for slot in list(self._slots.values()):
                if ke.intersects(zenoh.KeyExpr(slot.full)):
                    current = self._writer.current(slot)
                    if current is not None:
                        query.reply(slot.full, current[0], attachment=current[1])
        except Exception:
            log.exception("blackboard %s: query failed", self.node)

    def _on_stats_query(self, query: zenoh.Query) -> None:
        try:
            query.reply(query.key_expr, msgpack.packb(self.stats(), use_bin_type=True))
        except Exception:
            log.exception("blackboard %s: stats query failed", self.node)

    # ------------------------------------------------------------------ liveliness
    def _node_event(self, event: str, node: str) -> None:
        if self._closed:  # membership no longer matters, and callbacks could not write
            return
        with self._lock:
            if event == "join":
                if node in self._nodes:
                    return
                self._nodes.add(node)
            else:
                if node not in self._nodes:
                    return
                self._nodes.discard(node)
            cbs = list(self._node_cbs)
        for cb in cbs:
            try:
                cb(event, node)
            except Exception:
                if self._closed:  # closed while the callback ran (it could not write)
                    log.debug("on_nodes callback ended by close", exc_info=True)
                else:
                    log.exception("on_nodes callback failed")

    def _on_node(self, sample: zenoh.Sample) -> None:
        node = str(sample.key_expr).rsplit("/", 1)[-1]
        self._node_event("join" if sample.kind == zenoh.SampleKind.PUT else "leave", node)

    def _on_claim(self, sample: zenoh.Sample) -> None:
        try:
            node, t, key = self._parse_claim(str(sample.key_expr))
        except ValueError:
            return
        with self._lock:
            claims = self._claims.setdefault(key, {})
            if sample.kind == zenoh.SampleKind.PUT:
                claims[node] = t
            else:
                claims.pop(node, None)
                if not claims:
                    self._claims.pop(key, None)
            slot = self._slots.get(key)
            lost = (
                slot is not None
                and node != self.node
                and sample.kind == zenoh.SampleKind.PUT
                and (t, node) < (slot.claim_t, self.node)
            )
            if lost:
                self._lost[key] = node
        if lost:
            log.warning(
                "node %s: slot %r was claimed earlier by %s; further writes are refused",
                self.node,
                key,
                node,
            )

    def nodes(self) -> set[str]:
        """Names of the live nodes of this mission (including this one)."""
        with self._lock:
            return set(self._nodes)

    def on_nodes(self, callback: Callable[[str, str], Any]) -> None:
        """Call ``callback(event, node)`` with ``"join"``/``"leave"`` on membership changes.

        Nodes already alive are reported as joins at once. Callbacks run on Zenoh's liveliness
        thread: keep them short.
        """
        with self._lock:
            self._node_cbs.append(callback)
            present = sorted(self._nodes)
        for node in present:
            try:
                callback("join", node)
            except Exception:
                log.exception("on_nodes callback failed")

    # ------------------------------------------------------------------ stats / close
    def stats(self) -> dict[str, Any]:
        """Counters: sent/received per channel, rejected per reason, order and gap counts."""
        names = [c.name.lower() for c in Channel]
        sent = [0, 0, 0]
        for slot in list(self._slots.values()):
            sent[slot.channel] += slot.sent
        with self._lock:
            recv = list(self._received_gone)
            overflow = gaps = ooo = dups = 0
            for w in self._watches:
                for n in range(3):
                    recv[n] += w.received[n]
                overflow += w.overflow
                gaps += w.gaps
                ooo += w.out_of_order
                dups += w.duplicates
            rejected = dict(self._rejected)
            out = {
                "node": self.node,
                "mission": self.mission,
                "sent": dict(zip(names, sent, strict=True)),
                "batches": self._writer.batches,
                "received": dict(zip(names, recv, strict=True)),
                "rejected": rejected,
                "rejected_total": sum(rejected.values()),
                **self._counts,
                "gaps": gaps,
                "out_of_order": ooo,
                "duplicates": dups,
                "watch_overflow": overflow,
                "slots": len(self._replica),
                "nodes": sorted(self._nodes),
            }
        return out

    def close(self) -> None:
        """Undeclare everything and close the session (idempotent)."""
        if self._closed:
            return
        self._closed = True  # from now on write() raises and membership events are dropped
        for ent in (self._node_sub, self._claim_sub):
            try:
                ent.undeclare()
            except Exception:
                pass
        try:
            self._writer.close()  # a pending batch still leaves
        except Exception:
            log.exception("blackboard %s: last flush failed", self.node)
        for w in list(self._watches):
            w.close()
        for slot in list(self._slots.values()):
            for ent in (slot.pub, slot.token):
                try:
                    if ent is not None:
                        ent.undeclare()
                except Exception:
                    pass
        for ent in (self._token, self._queryable, self._stats_q):
            try:
                if ent is not None:
                    ent.undeclare()
            except Exception:
                pass
        try:
            self._session.close()
        except Exception:
            pass
