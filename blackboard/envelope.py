"""The record envelope (general path): encode, decode and check records, batches and blobs.

Wire format (documented for other languages in ``docs/blackboard.md``). One record is a msgpack
array of 8 elements::

    [1,            # envelope version
     "dacle",      # writer node name
     1234567,      # writer incarnation (uint63, random per Blackboard.open)
     1.7e9,        # incarnation start ("born"), float seconds since the Unix epoch (HLC)
     42,           # sequence number of this writer incarnation on this slot (from 1)
     1.7e9,        # HLC timestamp of the write, float seconds since the Unix epoch
     0,            # channel class: 0 control, 1 telemetry, 2 bulk
     <value>]      # nil, bool, int, float, str, bin, array, map (str keys), numpy ext

A burst of records to one slot may travel as one *batch*, a 6-element array
``[1, writer, incarnation, born, channel, [[seq, t, value], ...]]`` (seq increasing), and a
top-level ``bytes`` value of 4 KiB or more as a *blob record*: the Zenoh sample's attachment
is the 8-element envelope with a nil value, its payload the bytes (:func:`decode_sample`).
Values are checked by :mod:`blackboard.values`; the fixed layout our writers use, and the
decoder that reads it fast, are in :mod:`blackboard.fixedlayout`.
"""

from __future__ import annotations

import io
import threading
from typing import Any, NamedTuple

import msgpack

from blackboard.channel import MAX_CHANNEL
from blackboard.errors import RecordError
from blackboard.keys import MAX_NAME_LEN, NAME_FORBIDDEN
from blackboard.values import (
    DEFAULT_LIMITS,
    DELETED,
    Limits,
    check_value,
    default,
    ext_hook,
    validate_value,
)

_unpackb = msgpack.unpackb

ENVELOPE_VERSION = 1
#: incarnations and sequence numbers are below this (uint63: they fit any signed 64-bit int)
SEQ_END = 1 << 63
_NAME_BAD = frozenset(NAME_FORBIDDEN)


def new_packer() -> msgpack.Packer:
    """A reusable packer (one per slot: building a packer per record costs more than packing)."""
    return msgpack.Packer(default=default, use_bin_type=True)


def pack_checked(packer: msgpack.Packer, obj: Any) -> bytes:
    """``packer.pack(obj)``; a value msgpack cannot pack raises :class:`RecordError`."""
    try:
        return packer.pack(obj)
    except RecordError:
        packer.reset()
        raise
    except (TypeError, ValueError, OverflowError) as exc:
        packer.reset()
        raise RecordError("type", f"value cannot be encoded ({exc})") from None


_PACKER = threading.local()


def encode(
    *,
    writer: str,
    incarnation: int,
    born: float,
    seq: int,
    timestamp: float,
    channel: int,
    value: Any,
    limits: Limits = DEFAULT_LIMITS,
    validate: bool = True,
    packer: msgpack.Packer | None = None,
) -> bytes:
    """Encode one record (validating ``value`` first unless ``validate`` is false).

    ``packer`` (from :func:`new_packer`) must not be shared between threads.
    """
    if validate:
        validate_value(value, limits)
    if packer is None:
        packer = getattr(_PACKER, "p", None)
        if packer is None:
            packer = _PACKER.p = new_packer()
    data = pack_checked(
        packer, [ENVELOPE_VERSION, writer, incarnation, born, seq, timestamp, channel, value]
    )
    if len(data) > limits.max_record_bytes:
        raise RecordError("too_large", f"record of {len(data)} bytes")
    return data


class Envelope(NamedTuple):
    """A decoded, validated envelope."""

    writer: str
    incarnation: int
    born: float
    seq: int
    timestamp: float
    channel: int
    value: Any


def decode(data: bytes | memoryview, limits: Limits = DEFAULT_LIMITS) -> Envelope:
    """Decode and validate one record; raise :class:`RecordError` with a reason."""
    return Envelope._make(decode_fields(data, limits))


def _unpack(data: bytes | memoryview, limits: Limits) -> Any:
    """``msgpack.unpackb`` of one sample, its failures mapped to :class:`RecordError`.

    msgpack bounds every length by the input's own (so memory stays bounded by
    ``max_record_bytes``); the finer limits are checked on the decoded value.
    """
    if len(data) > limits.max_record_bytes:
        raise RecordError("too_large", f"record of {len(data)} bytes")
    try:
        return _unpackb(data, ext_hook=ext_hook(limits))
    except Exception as exc:
        raise _unpack_error(exc) from None


def _unpack_error(exc: Exception) -> RecordError:
    if isinstance(exc, RecordError):
        return exc
    if isinstance(exc, msgpack.OutOfData):
        return RecordError("truncated", "record ends before its msgpack value does")
    if isinstance(exc, msgpack.ExtraData):
        return RecordError("garbage", "trailing bytes after the record")
    if isinstance(exc, RecursionError):
        return RecordError("too_large", "nested too deep")
    msg = str(exc)
    if "map key" in msg:
        return RecordError("type", f"a map key is not a string ({msg})")
    # msgpack raises ValueError for both truncated input and bad bytes; tell them apart (a
    # length that "exceeds max_..." claims more than the input holds: msgpack's bounds are the
    # input's length)
    low = msg.lower()
    reason = "truncated" if "incomplete" in low or "exceeds max_" in low else "garbage"
    return RecordError(reason, f"not msgpack ({msg})")


def _fields(env: Any, limits: Limits) -> tuple:
    """Check one decoded envelope; the ``(writer, incarnation, born, seq, t, channel, value)``."""
    if type(env) is not list or len(env) != 8:
        raise RecordError("envelope", "record is not an 8-element msgpack array")
    version, writer, inc, born, seq, ts, ch, value = env
    if version != ENVELOPE_VERSION:
        raise RecordError("version", f"envelope version {version!r}, expected {ENVELOPE_VERSION}")
    if type(writer) is not str or not writer:
        raise RecordError("envelope", "writer (element 1) missing or not a string")
    if len(writer) > MAX_NAME_LEN or not _NAME_BAD.isdisjoint(writer):
        raise RecordError("envelope", f"writer {writer[:64]!r} is not a node name (a key chunk)")
    if (
        type(inc) is not int
        or type(seq) is not int
        or type(ch) is not int
        or not 0 <= inc < SEQ_END
        or not 1 <= seq < SEQ_END
    ):
        raise RecordError("envelope", f"bad incarnation/seq/channel ({inc!r}, {seq!r}, {ch!r})")
    if ch < 0 or ch > MAX_CHANNEL:
        raise RecordError("envelope", f"unknown channel {ch}")
    tb, tt = type(born), type(ts)
    if tb is not float:
        if tb is not int:
            raise RecordError("envelope", "born (element 3) is not a number")
        born = float(born)
    if tt is not float:
        if tt is not int:
            raise RecordError("envelope", "timestamp (element 5) is not a number")
        ts = float(ts)
    if ts - ts != 0 or born - born != 0:
        raise RecordError("envelope", "born/timestamp not finite")
    if ts <= 0.0 or born <= 0.0:
        raise RecordError("envelope", f"born/timestamp not after the epoch ({born}, {ts})")
    check_value(value, limits)
    return writer, inc, born, seq, ts, ch, value


def decode_fields(data: bytes | memoryview, limits: Limits = DEFAULT_LIMITS) -> tuple:
    """:func:`decode` as a plain ``(writer, incarnation, born, seq, t, channel, value)`` tuple."""
    return _fields(_unpack(data, limits), limits)


_NO_ERRORS: tuple[RecordError, ...] = ()


def check_entry(entry: Any, last_seq: int, limits: Limits) -> tuple[int, float, Any]:
    """Check one ``[seq, t, value]`` entry of a batch; ``seq`` must follow ``last_seq``."""
    if type(entry) is not list or len(entry) != 3:
        raise RecordError("envelope", "batch entry is not a [seq, t, value] array")
    seq, ts, value = entry
    if type(seq) is not int or seq <= last_seq or seq >= SEQ_END:
        raise RecordError("envelope", f"batch entry seq {seq!r} does not follow {last_seq}")
    tt = type(ts)
    if tt is not float:
        if tt is not int:
            raise RecordError("envelope", "batch entry timestamp is not a number")
        ts = float(ts)
    if ts - ts != 0:
        raise RecordError("envelope", "batch entry timestamp not finite")
    if ts <= 0.0:
        raise RecordError("envelope", f"batch entry timestamp {ts} not after the epoch")
    check_value(value, limits)
    return seq, ts, value


def _batch_length(payload: bytes) -> int:
    """The number of entries a batch's header announces (0 if it cannot be read: the general
    decode then says what is wrong). Reads the header only, a few KiB at most."""
    unpacker = msgpack.Unpacker(io.BytesIO(payload), read_size=4096)
    try:
        unpacker.read_array_header()
        for _ in range(5):  # version, writer, incarnation, born, channel
            unpacker.skip()
        return int(unpacker.read_array_header())
    except Exception:  # any malformed header: left to the general path
        return 0


def decode_sample(
    payload: bytes, attachment: bytes | None = None, limits: Limits = DEFAULT_LIMITS
) -> tuple[str, int, float, int, list[tuple[int, float, Any]], Any]:
    """Decode one Zenoh sample of a slot.

    Returns ``(writer, incarnation, born, channel, entries, errors)`` with ``entries`` the
    ``(seq, t, value)`` of its records in write order. A sample holds one record, a batch
    (``[1, writer, incarnation, born, channel, [[seq, t, value], ...]]``) or a blob record
    (``attachment`` is the envelope with a nil value, ``payload`` the value's raw bytes). A
    sample that does not decode raises :class:`RecordError`; a bad entry of a batch is returned
    in ``errors`` (a sequence of :class:`RecordError`) and the other entries still count.
    """
    if attachment is not None:
        env = _unpack(attachment, limits)
        if type(env) is list and len(env) == 8 and env[7] is DELETED:
            if payload:
                raise RecordError("envelope", "a deletion carries no payload")
            env[7] = None
            writer, inc, born, seq, ts, ch, _ = _fields(env, limits)
            return writer, inc, born, ch, [(seq, ts, DELETED)], _NO_ERRORS
        if type(env) is not list or len(env) != 8 or env[7] is not None:
            raise RecordError("envelope", "blob envelope is not an 8-element array with nil value")
        if len(payload) > limits.max_bin_len:
            raise RecordError("too_large", f"value: {len(payload)} bytes")
        env[7] = payload
        writer, inc, born, seq, ts, ch, value = _fields(env, limits)
        return writer, inc, born, ch, [(seq, ts, value)], _NO_ERRORS
    if payload[:1] == b"\x96":  # a batch: count its entries before building them
        n = _batch_length(payload)
        if n > limits.max_batch_entries:
            raise RecordError(
                "too_large", f"batch of {n} entries (limit {limits.max_batch_entries})"
            )
    env = _unpack(payload, limits)
    if type(env) is list and len(env) == 6:
        version, writer, inc, born, ch, entries = env
        # the header is checked as the envelope of a record without value
        writer, inc, born, _, _, ch, _ = _fields(
            [version, writer, inc, born, 1, 1.0, ch, None], limits
        )
        if type(entries) is not list or not entries:
            raise RecordError("envelope", "batch without entries")
        if len(entries) > limits.max_batch_entries:  # a header in another msgpack layout
            raise RecordError(
                "too_large", f"batch of {len(entries)} entries (limit {limits.max_batch_entries})"
            )
        out: list[tuple[int, float, Any]] = []
        errors: list[RecordError] = []
        last = 0
        max_bin, max_str = limits.max_bin_len, limits.max_str_len
        for item in entries:
            # the common entry is checked inline (a burst is hundreds of them); any other goes
            # through check_entry, which says what is wrong
            if type(item) is list and len(item) == 3:
                seq, ts, value = item
                tv = type(value)
                if (
                    type(seq) is int
                    and last < seq < SEQ_END
                    and type(ts) is float
                    and ts > 0.0
                    and ts - ts == 0.0
                    and (
                        (tv is bytes and len(value) <= max_bin)
                        or tv is int
                        or value is None
                        or (tv is float and value - value == 0.0)
                        or (tv is str and len(value) <= max_str)
                    )
                ):
                    out.append((seq, ts, value))
                    last = seq
                    continue
            try:
                entry = check_entry(item, last, limits)
            except RecordError as exc:
                errors.append(exc)
                continue
            out.append(entry)
            last = entry[0]
        return writer, inc, born, ch, out, errors or _NO_ERRORS
    writer, inc, born, seq, ts, ch, value = _fields(env, limits)
    return writer, inc, born, ch, [(seq, ts, value)], _NO_ERRORS
