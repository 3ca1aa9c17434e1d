"""The receive path: a Zenoh sample of a slot becomes the records the replica accepted.

``accept(sample)`` decodes (:mod:`blackboard.fixedlayout`, falling back on
:mod:`blackboard.envelope`), checks the writer's identity (:mod:`blackboard.identity`),
refuses what claims a time (or ``born``) beyond ``max_future``, runs the
registered validators, and applies the records to the :class:`~blackboard.replica.Replica`
(ownership and order). What it returns is handed to the watch whose sample it was; every
refusal is counted by :class:`~blackboard.rejections.Rejections`. It runs on the watch's own
thread (and on the caller's, for query replies).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Collection, Sequence
from typing import Any

import zenoh

from blackboard.channel import CHANNELS
from blackboard.errors import RecordError
from blackboard.fixedlayout import SampleDecoder
from blackboard.identity import KeyWriters
from blackboard.record import Record
from blackboard.rejections import Rejections
from blackboard.replica import Replica
from blackboard.validators import Check, Validators
from blackboard.values import DELETED, Limits

_PUT = zenoh.SampleKind.PUT
#: how often (s) the receive path looks for slots to forget
SWEEP_PERIOD = 10.0
_tuple_new = tuple.__new__


class Receiver:
    """Turns samples into accepted records for one node."""

    def __init__(
        self,
        prefix: str,
        limits: Limits,
        max_future: float,
        replica: Replica,
        validators: Validators,
        reject: Rejections,
        identify: Callable[[str, int, object | None], str | None],
        forgotten: Callable[[list[str]], None] = lambda keys: None,
        key_writers: KeyWriters | None = None,
    ) -> None:
        self._plen = len(prefix)
        self._limits = limits
        self._forgotten = forgotten
        self._next_sweep = time.time() + SWEEP_PERIOD
        self._identify = identify
        self._key_writers = key_writers
        self._allowed: dict[str, Collection[str] | None] = {}  # key_writers' answers per key
        self.max_future = max_future
        self._replica = replica
        self._validators = validators
        self._reject = reject
        self._decoder = SampleDecoder(limits)
        self._decode = self._decoder.decode  # knows each slot's writer prefix

    def accept(
        self, sample: zenoh.Sample, key: str | None = None, source: str | None = None
    ) -> Sequence[Record] | None:
        """Decode, check and apply one sample (a record or a batch of one writer's records).

        ``key`` is the slot's key when the caller knows it; ``source`` the Zenoh id of the
        session that sent it, when the sample's timestamp does not tell (a query reply).
        """
        data = sample.payload.to_bytes()
        if key is None:
            key = str(sample.key_expr)[self._plen :]
        att = sample.attachment
        reject = self._reject
        put = sample.kind == _PUT  # (each getter costs on the hot path: read once)
        if not put and att is None:
            reject("delete", "a delete without a deletion envelope", "unknown writer", key)
            return None
        try:
            writer, inc, born, ch, entries, bad = self._decode(
                key, data, None if att is None else att.to_bytes()
            )
        except RecordError as exc:
            reject(exc.reason, exc.detail, f"unknown writer ({key})", key)
            return None
        if bad:
            for exc in bad:
                reject(exc.reason, exc.detail, writer, key)
            if not entries:
                return None
        if source is None:
            stamp = sample.timestamp  # stamped by the sender's session (or its router)
            why = self._identify(writer, inc, None if stamp is None else stamp.get_id())
        else:
            why = self._identify(writer, inc, source)
        if why is None and self._key_writers is not None:
            why = self._writer_of_key(writer, key)
        if why is not None:
            reject("impersonation", why, writer, key)
            return None
        now = time.time()
        if now >= self._next_sweep:
            self.sweep(now)
        bound = now + self.max_future
        if born > bound:
            detail = f"born {born - now:.3f} s ahead (bound {self.max_future} s)"
            reject("future_timestamp", detail, writer, key)
            return None
        if entries[-1][1] > bound:
            entries = self._drop_future(entries, writer, key)
            if not entries:
                return None
        if not put or entries[0][2] is DELETED:
            self._deletion(key, writer, inc, born, ch, entries)
            return None
        validators = self._validators.for_key(key)
        if validators:
            entries = [e for e in entries if self._validate(validators, e[2], writer, key)]
            if not entries:
                return None
        chan = CHANNELS[ch]
        # tuple.__new__ skips the named tuple's Python-level __new__ (hot path)
        if len(entries) == 1:
            seq, ts, value = entries[0]
            recs: Sequence[Record] = (
                _tuple_new(Record, (key, value, writer, seq, ts, chan, inc, born)),
            )
        else:  # a sample's entries are in increasing seq (checked on decode)
            recs = [
                _tuple_new(Record, (key, value, writer, seq, ts, chan, inc, born))
                for seq, ts, value in entries
            ]
        refused = self._replica.apply(key, recs)
        if refused is not None:
            reject(refused[0], refused[1], writer, key)
            return None
        return recs

    def _writer_of_key(self, writer: str, key: str) -> str | None:
        """Why ``writer`` may not write ``key`` by the ``key_writers`` hook, or ``None``."""
        try:
            allowed = self._allowed[key]
        except KeyError:
            if len(self._allowed) >= self._limits.max_slots:
                self._allowed.clear()  # bounded like every per-key state
            allowed = self._allowed[key] = self._key_writers(key)
        if allowed is None or writer in allowed:
            return None
        return f"{writer!r} may not write {key!r} (its writers: {', '.join(sorted(allowed))})"

    def sweep(self, now: float) -> list[str]:
        """Forget the slots nobody writes any more (their writer is not alive and they were
        not written for ``limits.forget_after`` s): per-slot state stays bounded."""
        self._next_sweep = now + SWEEP_PERIOD
        keys = self._replica.stale(now, self._limits.forget_after)
        if keys:
            self._replica.forget(keys)
            self._decoder.forget(keys)
            self._validators.forget(keys)
            self._forgotten(keys)
        return keys

    def _deletion(
        self, key: str, writer: str, inc: int, born: float, ch: int, entries: list
    ) -> None:
        seq, ts, value = entries[0]
        if value is not DELETED or len(entries) != 1:
            self._reject("delete", "a delete whose envelope is not a deletion", writer, key)
            return
        deletion = _tuple_new(Record, (key, None, writer, seq, ts, CHANNELS[ch], inc, born))
        refused = self._replica.delete(key, deletion)
        if refused is not None:
            self._reject(refused[0], refused[1], writer, key)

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
        self, validators: tuple[tuple[str, Check], ...], value: Any, writer: str, key: str
    ) -> bool:
        for vkey, fn in validators:
            try:
                fn(value)
            except Exception as exc:  # any exception of a check rejects the record
                self._reject("validator", f"{vkey}: {exc}", writer, key)
                return False
        return True
