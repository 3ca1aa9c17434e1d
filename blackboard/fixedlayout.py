"""The fixed layout our writers use for a record's envelope, and the decoder that reads it fast.

Our writers pack a record's envelope in one fixed layout, which any msgpack decoder reads as
the same 8-element array: ``0x98``, version, the writer name, the incarnation as a uint64
(``0xcf``), born as a float64 (``0xcb``) -- the *record prefix*, the same for every record of
a writer incarnation -- then seq as a uint64, t as a float64, the channel as a positive
fixint, and the value (``0xc0``, nil, for a blob). Packing it is one ``struct`` call, and a
reader that has seen a writer's prefix once decodes its next records with one ``struct``
call as well (:class:`SampleDecoder`); anything else takes the general msgpack path of
:mod:`blackboard.envelope`, so both paths accept and reject exactly the same records.
"""

from __future__ import annotations

import struct
from typing import Any

import msgpack

from blackboard.channel import MAX_CHANNEL
from blackboard.envelope import _NO_ERRORS, ENVELOPE_VERSION, SEQ_END, decode_sample
from blackboard.values import DEFAULT_LIMITS, DELETED_PACKED, Limits, check_value, ext_hook

_unpackb = msgpack.unpackb

#: how many slots' writer prefixes a decoder remembers (beyond, new slots take the general path)
MAX_KNOWN_SLOTS = 1 << 16

_HEAD = struct.Struct(">BQBdB")  # 0xcf seq, 0xcb t, channel
_BLOB_HEAD = struct.Struct(">BQBdBB")  # ... and 0xc0 (nil value)
_HEAD_LEN = _HEAD.size
_BLOB_HEAD_LEN = _BLOB_HEAD.size


def record_prefix(writer: str, incarnation: int, born: float) -> bytes:
    """The fixed first bytes of every record of one writer incarnation (see above)."""
    if not 0 <= incarnation < 1 << 64:
        raise ValueError(f"incarnation {incarnation} is not a uint64")
    return (
        b"\x98"
        + msgpack.packb(ENVELOPE_VERSION)
        + msgpack.packb(writer)
        + b"\xcf"
        + incarnation.to_bytes(8, "big")
        + b"\xcb"
        + struct.pack(">d", born)
    )


def pack_head(prefix: bytes, seq: int, t: float, channel: int) -> bytes:
    """A record's envelope up to its value, in the fixed layout; append the packed value."""
    return prefix + _HEAD.pack(0xCF, seq, 0xCB, t, channel)


def pack_deletion(prefix: bytes, seq: int, t: float, channel: int) -> bytes:
    """A deletion's envelope (the attachment of a Zenoh delete): its value is ext type 2."""
    return prefix + _HEAD.pack(0xCF, seq, 0xCB, t, channel) + DELETED_PACKED


def pack_blob_head(prefix: bytes, seq: int, t: float, channel: int) -> bytes:
    """A blob record's envelope (nil value), in the fixed layout."""
    return prefix + _BLOB_HEAD.pack(0xCF, seq, 0xCB, t, channel, 0xC0)


class SampleDecoder:
    """:func:`decode_sample` that remembers each slot's writer prefix, for the fixed layout.

    The first record of a writer incarnation on a slot takes the general path; its prefix is
    then known, and a later sample of the slot that starts with it and follows the fixed layout
    is read with one ``struct`` call. Whatever the fast path does not recognise goes the general
    way, so both accept and reject exactly the same records. Not thread-safe per slot (a slot's
    samples arrive on one watch thread).
    """

    def __init__(self, limits: Limits = DEFAULT_LIMITS) -> None:
        self.limits = limits
        self._known: dict[str, tuple[bytes, str, int, float]] = {}

    def forget(self, keys: list[str]) -> None:
        """Forget the writer prefixes of ``keys``."""
        for key in keys:
            self._known.pop(key, None)

    def decode(
        self, key: str, payload: bytes, attachment: bytes | None
    ) -> tuple[str, int, float, int, list[tuple[int, float, Any]], Any]:
        known = self._known.get(key)
        if known is not None:
            prefix, writer, inc, born = known
            n = len(prefix)
            if attachment is not None:
                if len(attachment) == n + _BLOB_HEAD_LEN and attachment.startswith(prefix):
                    cf, seq, cb, t, ch, nil = _BLOB_HEAD.unpack_from(attachment, n)
                    if (
                        cf == 0xCF
                        and cb == 0xCB
                        and nil == 0xC0
                        and ch <= MAX_CHANNEL
                        and 1 <= seq < SEQ_END
                        and t > 0.0
                        and t - t == 0.0
                        and len(payload) <= self.limits.max_bin_len
                    ):
                        return writer, inc, born, ch, [(seq, t, payload)], _NO_ERRORS
            elif (
                payload.startswith(prefix)
                and n + _HEAD_LEN < len(payload) <= self.limits.max_record_bytes
            ):
                cf, seq, cb, t, ch = _HEAD.unpack_from(payload, n)
                if (
                    cf == 0xCF
                    and cb == 0xCB
                    and ch <= MAX_CHANNEL
                    and 1 <= seq < SEQ_END
                    and t > 0.0
                    and t - t == 0.0
                ):
                    value = _value_at(payload, n + _HEAD_LEN, self.limits)
                    if value is not _UNKNOWN:
                        return writer, inc, born, ch, [(seq, t, value)], _NO_ERRORS
        out = decode_sample(payload, attachment, self.limits)
        writer, inc, born = out[0], out[1], out[2]
        if known is None or known[1:] != (writer, inc, born):
            if len(self._known) < MAX_KNOWN_SLOTS:  # (the general path checked inc)
                self._known[key] = (record_prefix(writer, inc, born), writer, inc, born)
        return out


_UNKNOWN = object()


def _value_at(data: bytes, at: int, limits: Limits) -> Any:
    """The value that fills ``data`` from ``at`` on, checked; ``_UNKNOWN`` if it does not."""
    tag = data[at]
    if tag == 0xC4 and len(data) == at + 2 + data[at + 1]:  # bin 8: most small values
        return data[at + 2 :]
    try:
        value = _unpackb(memoryview(data)[at:], ext_hook=ext_hook(limits))
        check_value(value, limits)
    except Exception:  # the general path says what is wrong
        return _UNKNOWN
    return value


def pack_batch_prefix(
    writer: str, incarnation: int, born: float, channel: int, packer: msgpack.Packer
) -> bytes:
    """The fixed start of a batch of this writer incarnation on one channel (see module doc).

    A batch is this prefix followed by the msgpack array of its ``[seq, t, value]`` entries.
    """
    return b"\x96" + b"".join(
        packer.pack(x) for x in (ENVELOPE_VERSION, writer, incarnation, born, channel)
    )


def array_header(n: int) -> bytes:
    """The msgpack header of an array of ``n`` items."""
    if n < 16:
        return bytes((0x90 | n,))
    if n < 1 << 16:
        return b"\xdc" + n.to_bytes(2, "big")
    return b"\xdd" + n.to_bytes(4, "big")
