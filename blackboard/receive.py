"""The receive path: a Zenoh sample of a slot becomes the records the replica accepted.

``accept(sample)`` decodes (:mod:`blackboard.fixedlayout`, falling back on
:mod:`blackboard.envelope`), refuses what claims a time beyond ``max_future``, runs the
registered validators, and applies the records to the :class:`~blackboard.replica.Replica`
(ownership and order). What it returns is handed to the watch whose sample it was; every
refusal is counted by :class:`~blackboard.rejections.Rejections`. It runs on the watch's own
thread (and on the caller's, for query replies).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import zenoh

from blackboard.channel import CHANNELS
from blackboard.errors import RecordError
from blackboard.fixedlayout import SampleDecoder
from blackboard.record import Record
from blackboard.rejections import Rejections
from blackboard.replica import Replica
from blackboard.validators import Check, Validators
from blackboard.values import Limits

_PUT = zenoh.SampleKind.PUT
_tuple_new = tuple.__new__

#: ``accept(sample, key=None)``: the accepted records of a sample (``None`` when none were);
#: ``key`` is the slot's key when the caller knows it (a watch on one slot)
Accept = Callable[[zenoh.Sample, "str | None"], "Sequence[Record] | None"]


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
    ) -> None:
        self._plen = len(prefix)
        self.max_future = max_future
        self._replica = replica
        self._validators = validators
        self._reject = reject
        self._decode = SampleDecoder(limits).decode  # knows each slot's writer prefix

    def accept(self, sample: zenoh.Sample, key: str | None = None) -> Sequence[Record] | None:
        """Decode, check and apply one sample (a record or a batch of one writer's records)."""
        data = sample.payload.to_bytes()
        if not data and sample.kind != _PUT:  # a delete has no payload; no record is empty
            return None
        if key is None:
            key = str(sample.key_expr)[self._plen :]
        att = sample.attachment
        reject = self._reject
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
        if entries[-1][1] > time.time() + self.max_future:
            entries = self._drop_future(entries, writer, key)
            if not entries:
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
