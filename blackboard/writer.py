"""The writing side of a node: sequence numbers, envelopes, and batches of bursts.

A record leaves as soon as it is written, unless it comes in a burst. A write within
``Batching.window`` of the slot's previous write joins a batch: one Zenoh sample that carries
``[1, writer, incarnation, born, channel, [[seq, t, value], ...]]``. The batch is sent when it
holds ``records`` records or ``bytes`` bytes, when it is ``delay`` old, before this node writes
any other slot, and on flush or close; a flusher thread also sends it once the burst pauses
for ``idle``. A burst written at once (:meth:`Writer.send_burst`, ``Blackboard.write_many``)
is one batch however slowly its records come. At most one slot has a batch pending at a time,
so a node's records leave in the order they were written, across all its slots.

This is what zenoh does below us (it batches messages on a link), lifted to the level where the
cost is: Python's per-sample work. A lone record pays no delay. A burst pays one sample per
batch on both sides instead of one per record. A top-level ``bytes`` value of ``BLOB_MIN``
bytes or more travels as a *blob record*: the envelope in the sample's attachment, the bytes
as its payload, so they are never copied into an envelope.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from blackboard.channel import Channel
from blackboard.envelope import ENVELOPE_VERSION, new_packer, pack_checked
from blackboard.errors import RecordError
from blackboard.fixedlayout import (
    array_header,
    pack_batch_prefix,
    pack_blob_head,
    pack_deletion,
    pack_head,
    record_prefix,
)
from blackboard.record import Record
from blackboard.repair import HISTORY_RECORDS
from blackboard.values import INT_MIN, UINT_MAX, Limits, validate_value

log = logging.getLogger("blackboard")

#: a ``bytes``/``str`` value up to this length joins a batch without being packed first
BATCH_VALUE_MAX = 1024
#: any other value joins a batch if its packed ``[seq, t, value]`` entry is at most this long
BATCH_ENTRY_MAX = 2048
#: a top-level ``bytes`` value from this length on travels as a blob record
BLOB_MIN = 4096

_tuple_new = tuple.__new__
_perf = time.perf_counter


@dataclass(frozen=True)
class Batching:
    """When a burst of writes to one slot travels as one sample (times in seconds)."""

    window: float = 50e-6  # a write this soon after the slot's previous one joins a batch
    delay: float = 1e-3  # a batch leaves at the latest this long after its first record,
    records: int = 512  # ... or when it holds this many records,
    bytes: int = 49152  # ... or this many bytes (one zenoh batch holds 64 KiB),
    idle: float = 200e-6  # ... or once no write came for this long (the burst is over)

    def __post_init__(self) -> None:
        if not (
            self.window >= 0
            and self.delay > 0
            and self.idle > 0
            and self.records >= 1
            and self.bytes >= 1
        ):
            raise ValueError(
                f"bad batching {self}: window >= 0, delay and idle > 0, records/bytes >= 1"
            )


#: batching off: every record is its own sample
NO_BATCHING = Batching(window=0.0)


class Slot:
    """Writer-side state of one slot this node writes."""

    __slots__ = (
        "key",
        "full",
        "channel",
        "ch",
        "pub",
        "token",
        "claim_t",
        "seq",
        "sent",
        "packer",
        "prefix",
        "last_end",
        "send",
        "bytes",
        "bursting",
        "history",
    )

    def __init__(self, key: str, full: str, channel: Channel) -> None:
        self.key = key
        self.full = full
        self.channel = channel
        self.ch = int(channel)
        self.pub: Any = None
        self.token: Any = None
        self.claim_t = 0
        self.seq = 0
        self.sent = 0
        self.bytes = 0  # sample payload + attachment bytes this slot handed to Zenoh
        self.packer = new_packer()  # used under the writer's lock only
        self.prefix = b""  # of a batch
        self.last_end = 0.0  # perf_counter() when the last write returned: is this a burst?
        self.send: Callable[[Any], int] | None = None
        self.bursting = False  # inside Writer.send_burst: every record joins the batch
        # CONTROL only: the last records sent, for readers that repair a gap (blackboard.repair)
        self.history: deque[Record] | None = (
            deque(maxlen=HISTORY_RECORDS) if channel is Channel.CONTROL else None
        )


class _Batch:
    __slots__ = ("owner", "entries", "size", "t0", "hlc0", "packed")

    def __init__(self) -> None:
        self.owner: Slot | None = None
        self.entries: list = []  # (seq, t, value) tuples, or packed entries when ``packed``
        self.size = 0
        self.t0 = 0.0  # perf_counter() of the first record
        self.hlc0 = 0.0  # HLC time of the first record
        self.packed = False


class Writer:
    """Sends the records of one node (one incarnation); one lock orders all its writes."""

    def __init__(
        self,
        node: str,
        incarnation: int,
        born: float,
        new_timestamp: Callable[[], Any],
        replica: dict[str, Record],
        limits: Limits,
        batching: Batching,
    ) -> None:
        self.node = node
        self.incarnation = incarnation
        self.born = born
        self._head = record_prefix(node, incarnation, born)  # of every record it writes
        self.limits = limits
        self.batching = batching
        self._new_timestamp = new_timestamp
        self._replica = replica
        self._lock = threading.Lock()
        self._batch = _Batch()
        self._flusher: threading.Thread | None = None
        self._flusher_on = False
        self._wake = threading.Event()
        self._closed = False
        self.batches = 0  # batches sent (each one sample carrying several records)

    # ------------------------------------------------------------------ the hot path
    def attach(self, slot: Slot) -> None:
        """Give ``slot`` (claimed, with its publisher) its ``send(value) -> seq`` function."""
        slot.prefix = pack_batch_prefix(
            self.node, self.incarnation, self.born, slot.ch, slot.packer
        )
        slot.send = self._sender(slot)

    def _sender(self, slot: Slot) -> Callable[[Any], int]:
        # everything the hot path touches is bound to a local of this closure: attribute
        # look-ups are most of what a write costs in Python
        lock, new_ts, perf = self._lock, self._new_timestamp, _perf
        node, inc, born = self.node, self.incarnation, self.born
        key, ch, chan = slot.key, slot.ch, slot.channel
        packer = slot.packer
        put = slot.pub.put
        replica, limits = self._replica, self.limits
        keep = slot.history.append if slot.history is not None else None
        max_bin, max_str, max_rec = limits.max_bin_len, limits.max_str_len, limits.max_record_bytes
        cfg = self.batching
        window, delay = cfg.window, cfg.delay
        max_n = min(cfg.records, limits.max_batch_entries)  # what readers accept
        max_bytes = min(cfg.bytes, max_rec - 64)  # a batch is a record for the reader's limits
        batch, flush = self._batch, self._flush_locked
        head = self._head

        def packed(obj: list) -> bytes:
            return pack_checked(packer, obj)

        def send_blob(value: bytes) -> int:
            # the envelope (nil value) is the attachment, the bytes are the payload: no copy
            with lock:
                ts = new_ts()
                t = ts.get_time_as_ntp64().as_secs_f64()
                seq = slot.seq + 1
                if batch.owner is not None:
                    flush()
                att = pack_blob_head(head, seq, t, ch)
                put(value, attachment=att, timestamp=ts)
                slot.bytes += len(value) + len(att)
                slot.last_end = perf()
                slot.seq = seq
                slot.sent += 1
                rec = _tuple_new(Record, (key, value, node, seq, t, chan, inc, born))
                replica[key] = rec
                if keep is not None:
                    keep(rec)
            return seq

        def send(value: Any) -> int:
            tv = type(value)
            if tv is bytes:
                size = len(value)
                if size > max_bin:
                    raise RecordError("too_large", f"value: {size} bytes")
                if size >= BLOB_MIN:
                    return send_blob(value)
                small = size <= BATCH_VALUE_MAX
            elif tv is str:
                if len(value) > max_str:
                    raise RecordError("too_large", f"value: string of {len(value)} characters")
                small = len(value) <= BATCH_VALUE_MAX
                size = 4 * len(value)  # at most this many bytes in UTF-8
            elif tv is int:
                if value < INT_MIN or value > UINT_MAX:
                    raise RecordError("too_large", f"value: integer {value} does not fit 64 bits")
                size, small = 9, True
            elif tv is float:
                if value - value != 0.0:
                    raise RecordError("not_finite", f"value: {value} is not finite")
                size, small = 9, True
            elif value is None or tv is bool:
                size, small = 1, True
            else:
                validate_value(value, limits)
                size, small = 0, False
            with lock:
                seq = slot.seq + 1
                joining = batch.owner is slot
                if joining:
                    # a record joining a batch takes the batch's HLC time plus the monotonic
                    # time since: one HLC stamp per batch (three Zenoh calls fewer per record)
                    ts = None
                    now = perf()
                    t = batch.hlc0 + (now - batch.t0)
                else:
                    ts = new_ts()
                    t = ts.get_time_as_ntp64().as_secs_f64()
                    now = perf()
                    if batch.owner is not None:
                        flush()  # never let a record overtake an earlier one
                        now = perf()
                    joining = now - slot.last_end < window or slot.bursting
                if joining:
                    if small:
                        entry: Any = (seq, t, value)
                        size += 24
                    else:
                        entry = packed([seq, t, value])
                        size = len(entry)
                    if size > BATCH_ENTRY_MAX or size > max_bytes:
                        joining = False  # too big to gain anything from a batch
                    if batch.owner is slot and (not joining or batch.size + size > max_bytes):
                        flush()
                        now = perf()
                if joining:
                    if batch.owner is slot:
                        batch.entries.append(entry)
                        batch.size += size
                        if not small:
                            batch.packed = True
                        if len(batch.entries) >= max_n or (
                            now - batch.t0 >= delay and not slot.bursting
                        ):
                            flush()
                            now = perf()
                    else:
                        batch.owner, batch.entries, batch.size = slot, [entry], size
                        batch.t0, batch.hlc0, batch.packed = now, t, not small
                        if not self._flusher_on:
                            self._wake_flusher()
                else:
                    data = pack_head(head, seq, t, ch) + packed(value)
                    if len(data) > max_rec:
                        raise RecordError("too_large", f"record of {len(data)} bytes")
                    put(data, timestamp=ts)
                    slot.bytes += len(data)
                    now = perf()
                slot.last_end = now
                slot.seq = seq
                slot.sent += 1
                rec = _tuple_new(Record, (key, value, node, seq, t, chan, inc, born))
                replica[key] = rec
                if keep is not None:
                    keep(rec)
            return seq

        return send

    def send_burst(self, slot: Slot, values: list[Any]) -> list[int]:
        """Send ``values`` to ``slot`` as one batch (one sample), however long the burst takes;
        their seqs. It is split only where a batch is full (``records``, ``bytes``), where a
        value is too big for a batch entry, or where another thread writes another slot of this
        node meanwhile. With batching off (``window`` 0) every record goes alone.

        A router's per-source rate limit counts a sample, not a record: a vehicle's poses of
        one lockstep step pass it together instead of all but the first being dropped.
        """
        if self.batching.window <= 0 or len(values) < 2:
            return [slot.send(v) for v in values]
        slot.bursting = True
        try:
            return [slot.send(v) for v in values]
        finally:
            slot.bursting = False
            self.flush()

    def delete(self, slot: Slot) -> int:
        """Delete ``slot``: a Zenoh delete whose attachment is the deletion's envelope (its
        seq follows the slot's last record); the local replica forgets the slot."""
        with self._lock:
            if self._batch.owner is not None:
                self._flush_locked()  # never let the deletion overtake a record
            ts = self._new_timestamp()
            t = ts.get_time_as_ntp64().as_secs_f64()
            seq = slot.seq + 1
            slot.pub.delete(attachment=pack_deletion(self._head, seq, t, slot.ch), timestamp=ts)
            slot.seq = seq
            self._replica.pop(slot.key, None)
        return seq

    # ------------------------------------------------------------------ batches
    def _flush_locked(self) -> None:
        """Send the pending batch (called with the lock held)."""
        batch = self._batch
        slot, entries, is_packed = batch.owner, batch.entries, batch.packed
        batch.owner, batch.entries, batch.size, batch.packed = None, [], 0, False
        pack = slot.packer.pack
        if is_packed:
            body = array_header(len(entries)) + b"".join(
                e if type(e) is bytes else pack(e) for e in entries
            )
        else:
            body = pack(entries)  # values were checked on write: this cannot fail
        slot.pub.put(slot.prefix + body)  # the session stamps it with its HLC
        slot.bytes += len(slot.prefix) + len(body)
        self.batches += 1

    def flush(self) -> None:
        """Send the pending batch now."""
        with self._lock:
            if self._batch.owner is not None:
                self._flush_locked()

    def _wake_flusher(self) -> None:
        """Have the flusher thread watch the pending batch (called with the lock held)."""
        self._flusher_on = True
        if self._flusher is None:
            self._flusher = threading.Thread(
                target=self._flush_loop, name=f"bb-flush-{self.node}", daemon=True
            )
            self._flusher.start()
        self._wake.set()

    def _flush_loop(self) -> None:
        """Send the pending batch once its burst paused for ``idle``.

        The writer itself sends a batch that is ``delay`` old, on its next write; if there is
        no next write, the burst has paused and the idle rule sends it, so this thread only
        watches for pauses. It sleeps until the pause would be ``idle`` long and takes the
        lock only to send: every wake needs the GIL, and a poll under the writer's lock every
        100 us during a burst cost the writer a good part of its rate. After 10 ms without a
        batch it waits for the writer's wake-up (decided under the lock, so that a batch
        started meanwhile always wakes it again).
        """
        idle, batch, lock = self.batching.idle, self._batch, self._lock
        delay = self.batching.delay if self.batching.idle > self.batching.delay else None
        while not self._closed:
            self._wake.wait()
            self._wake.clear()
            quiet_since = _perf()
            while not self._closed:
                owner = batch.owner  # read without the lock: the writer sends most batches
                if owner is None:
                    if _perf() - quiet_since > 0.01:
                        with lock:
                            if batch.owner is None:
                                self._flusher_on = False
                                break
                    time.sleep(idle)
                    continue
                quiet_since = now = _perf()
                if owner.bursting:  # send_burst sends it at the burst's end
                    time.sleep(idle)
                    continue
                due = owner.last_end + idle
                if delay is not None:  # a pause longer than delay: the delay comes first
                    due = min(due, batch.t0 + delay)
                wait = due - now
                if wait > 0:
                    time.sleep(wait)
                    continue
                with lock:
                    owner = batch.owner
                    now = _perf()
                    if (owner is not None and not owner.bursting) and (
                        now - owner.last_end >= idle
                        or (delay is not None and now - batch.t0 >= delay)
                    ):
                        try:
                            self._flush_locked()
                        except Exception:  # the session is closing under us
                            log.exception("blackboard %s: batch flush failed", self.node)

    def close(self) -> None:
        """Send what is pending and stop the flusher."""
        try:
            self.flush()
        finally:
            self._closed = True
            self._wake.set()

    # ------------------------------------------------------------------ queries
    def current(self, slot: Slot) -> tuple[bytes, bytes | None] | None:
        """``(payload, attachment)`` of a sample with the slot's current record, or ``None``."""
        rec = self._replica.get(slot.key)
        if rec is None or rec.writer != self.node or rec.incarnation != self.incarnation:
            return None
        return self._sample(slot, rec)

    def history(
        self, slot: Slot, since: int, until: int, incarnation: int, recent: int | None = None
    ) -> list[tuple[bytes, bytes | None]]:
        """Samples of the slot's kept records with ``since <= seq <= until``, and among its
        last ``recent`` records if given (CONTROL slots keep their last
        :data:`~blackboard.repair.HISTORY_RECORDS`; none of another incarnation: a restarted
        writer holds nothing of its predecessor's)."""
        if slot.history is None or incarnation != self.incarnation:
            return []
        with self._lock:
            if recent is not None:
                since = max(since, slot.seq - recent + 1)
            recs = [r for r in slot.history if since <= r.seq <= until]
        return [self._sample(slot, r) for r in recs]

    def _sample(self, slot: Slot, rec: Record) -> tuple[bytes, bytes | None]:
        packer = new_packer()  # queries run on zenoh's threads: not the slot's packer
        fields = [ENVELOPE_VERSION, self.node, self.incarnation, self.born, rec.seq, rec.timestamp]
        fields.append(slot.ch)
        if type(rec.value) is bytes and len(rec.value) >= BLOB_MIN:
            return rec.value, packer.pack([*fields, None])
        return packer.pack([*fields, rec.value]), None
