"""Record codec: a small versioned msgpack envelope, numpy arrays as an ext type, validation.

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

A numpy array is msgpack ext type 1 whose data is ``msgpack([dtype_str, [shape...], bin])``
(C order, ``dtype_str`` as numpy writes it, e.g. ``"<f8"``, ``"|u1"``).

Validation on decode (and on encode, so a writer learns at once): only those types; floats and
float arrays finite; map keys strings; nesting depth, string, bin and array sizes bounded; an
array's byte length equals its dtype and shape; fields named ``cov`` or ``*_cov`` are square,
symmetric, positive-definite (Cholesky). Failures raise :class:`RecordError` carrying a short
machine ``reason`` (counted by the blackboard) and a human message naming the field.
"""

from __future__ import annotations

import math
import struct
import threading
from dataclasses import dataclass
from typing import Any, NamedTuple

import msgpack
import numpy as np
from scipy.linalg.lapack import dpotrf as _potrf

_unpackb = msgpack.unpackb

ENVELOPE_VERSION = 1
EXT_NDARRAY = 1

#: dtypes allowed in an array (kind + itemsize); object/void/str arrays never travel.
ALLOWED_DTYPES = frozenset(
    np.dtype(t).str
    for t in (
        "bool",
        "int8",
        "int16",
        "int32",
        "int64",
        "uint8",
        "uint16",
        "uint32",
        "uint64",
        "float16",
        "float32",
        "float64",
        ">i2",
        ">i4",
        ">i8",
        ">u2",
        ">u4",
        ">u8",
        ">f2",
        ">f4",
        ">f8",
    )
)


@dataclass(frozen=True)
class Limits:
    """Size limits applied to every record (bytes and counts)."""

    max_record_bytes: int = 32 * 1024 * 1024
    max_depth: int = 32
    max_str_len: int = 1 << 20
    max_bin_len: int = 32 * 1024 * 1024
    max_items: int = 1 << 20  # per list / map
    max_ndim: int = 8


DEFAULT_LIMITS = Limits()

#: msgpack integers: int64 and uint64
INT_MIN, UINT_MAX = -(1 << 63), (1 << 64) - 1


class RecordError(ValueError):
    """A record that cannot be encoded or was rejected on decode.

    ``reason`` is a short stable token (``"garbage"``, ``"truncated"``, ``"not_finite"``,
    ``"covariance"``, ``"too_large"``, ``"type"``, ``"array"``, ``"envelope"``, ``"version"``,
    ``"validator"`` ...) used as the key of the rejection counters.
    """

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(f"{reason}: {message}")
        self.reason = reason
        self.detail = message


# ------------------------------------------------------------------------------ numpy ext


def _default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        dt = obj.dtype.str
        if dt not in ALLOWED_DTYPES:
            raise RecordError("array", f"dtype {obj.dtype} cannot travel")
        arr = np.ascontiguousarray(obj)
        return msgpack.ExtType(
            EXT_NDARRAY, msgpack.packb([dt, list(arr.shape), arr.tobytes()], use_bin_type=True)
        )
    if isinstance(obj, np.generic):  # numpy scalars become plain Python numbers
        return obj.item()
    if isinstance(obj, tuple):
        return list(obj)
    raise RecordError("type", f"{type(obj).__name__} is not a blackboard value")


def _ext_hook(code: int, data: bytes) -> Any:
    if code != EXT_NDARRAY:
        raise RecordError("type", f"unknown msgpack ext type {code}")
    try:
        dt, shape, raw = msgpack.unpackb(data, raw=False, use_list=True)
    except Exception as exc:  # any malformed inner payload
        raise RecordError("array", f"malformed array ({exc})") from None
    if not isinstance(dt, str) or dt not in ALLOWED_DTYPES:
        raise RecordError("array", f"dtype {dt!r} not allowed")
    if (
        not isinstance(shape, list)
        or len(shape) > DEFAULT_LIMITS.max_ndim
        or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in shape)
    ):
        raise RecordError("array", f"bad shape {shape!r}")
    if not isinstance(raw, bytes):
        raise RecordError("array", "array data is not bytes")
    dtype = np.dtype(dt)
    if math.prod(shape) * dtype.itemsize != len(raw):
        raise RecordError(
            "array", f"{len(raw)} bytes do not match dtype {dt} and shape {tuple(shape)}"
        )
    # read-only view on the received bytes: no copy, and a replica cannot be mutated in place
    return np.frombuffer(raw, dtype=dtype).reshape(shape)


# ------------------------------------------------------------------------------ validation


def _path_str(path: Any) -> str:
    """The field name of a lazy ``path``: ``"value"`` or ``(parent, key)`` pairs, built only
    when a check fails (formatting a name for every element would cost more than the checks)."""
    parts = []
    while type(path) is tuple:
        path, key = path
        parts.append(f"[{key}]" if type(key) is int else f".{key}")
    return path + "".join(reversed(parts))


def _bad(reason: str, path: Any, what: str) -> RecordError:
    """A :class:`RecordError` whose message starts with the field's name."""
    return RecordError(reason, f"{_path_str(path)}: {what}")


def _check_cov(arr: Any, path: Any) -> None:
    """A covariance: square, finite, symmetric (to 1e-9 of its largest entry) and positive-
    definite (Cholesky)."""
    if not isinstance(arr, np.ndarray):
        try:
            arr = np.asarray(arr, dtype=np.float64)
        except (TypeError, ValueError):
            raise _bad("covariance", path, "covariance is not numeric") from None
    if arr.ndim != 2 or arr.shape[0] != arr.shape[1] or arr.shape[0] == 0:
        raise _bad("covariance", path, f"covariance must be square, got {arr.shape}")
    if arr.dtype.kind not in "fiu":
        raise _bad("covariance", path, f"covariance dtype {arr.dtype} is not numeric")
    a = arr.astype(np.float64, copy=False)
    if not np.isfinite(a).all():
        raise _bad("not_finite", path, "covariance contains NaN or infinity")
    # |a - a^T| <= 1e-9 * max|a|, as np.allclose(a, a.T, rtol=0, atol=...) at a fraction of
    # its cost on the small matrices that travel
    if np.abs(a - a.T).max() > 1e-9 * max(float(np.abs(a).max()), 1e-300):
        raise _bad("covariance", path, "covariance not symmetric")
    # Cholesky straight from LAPACK (np.linalg.cholesky costs 4x more on a 3x3): info > 0
    # when the matrix is not positive-definite
    if _potrf(a, lower=1, clean=0)[1] != 0:
        raise _bad("covariance", path, "covariance not positive-definite")


_NUMBER_TYPES = (frozenset((float,)), frozenset((int,)), frozenset((int, float)))


def _plain_numbers_ok(v: list | tuple) -> bool:
    """Whether ``v`` holds only finite floats and 64-bit ints (checked at C speed); ``False``
    also when it holds anything else, which the element-wise walk then looks at."""
    types = frozenset(map(type, v))
    if types not in _NUMBER_TYPES:
        return False
    if int in types:
        ints = [x for x in v if type(x) is int] if float in types else v
        if min(ints) < INT_MIN or max(ints) > UINT_MAX:
            return False
    return all(map(math.isfinite, v))


def validate_value(value: Any, limits: Limits = DEFAULT_LIMITS) -> None:
    """Check a value against the generic rules; raise :class:`RecordError` naming the field.

    The walk is iterative (no recursion limit games) and touches each container once; a list
    of plain numbers (a position, a row of a matrix) is checked in one go.
    """
    stack: list[tuple[Any, Any, int]] = [(value, "value", 0)]
    pop = stack.pop
    push = stack.append
    while stack:
        v, path, depth = pop()
        t = type(v)
        if t is float:
            if v - v != 0.0:  # NaN or ±inf, cheaper than math.isfinite on the hot path
                raise _bad("not_finite", path, f"{v} is not finite")
        elif t is int:
            if v < INT_MIN or v > UINT_MAX:
                raise _bad("too_large", path, f"integer {v} does not fit in 64 bits")
        elif t is bool or v is None:
            continue
        elif t is str:
            if len(v) > limits.max_str_len:
                raise _bad("too_large", path, f"string of {len(v)} characters")
        elif t is bytes or t is bytearray or t is memoryview:
            if len(v) > limits.max_bin_len:
                raise _bad("too_large", path, f"{len(v)} bytes")
        elif t is dict:
            if depth >= limits.max_depth:
                raise _bad("too_large", path, f"nested deeper than {limits.max_depth}")
            if len(v) > limits.max_items:
                raise _bad("too_large", path, f"map of {len(v)} items")
            for k, item in v.items():
                if type(k) is not str:
                    raise _bad("type", path, f"map key {k!r} is not a string")
                if k == "cov" or k.endswith("_cov"):
                    _check_cov(item, (path, k))
                push((item, (path, k), depth + 1))
        elif t is list or t is tuple:
            if depth >= limits.max_depth:
                raise _bad("too_large", path, f"nested deeper than {limits.max_depth}")
            if len(v) > limits.max_items:
                raise _bad("too_large", path, f"list of {len(v)} items")
            if v and _plain_numbers_ok(v):
                continue
            for n, item in enumerate(v):
                push((item, (path, n), depth + 1))
        elif isinstance(v, np.ndarray):
            if v.dtype.str not in ALLOWED_DTYPES:
                raise _bad("array", path, f"dtype {v.dtype} cannot travel")
            if v.ndim > limits.max_ndim:
                raise _bad("array", path, f"{v.ndim} dimensions")
            if v.nbytes > limits.max_bin_len:
                raise _bad("too_large", path, f"array of {v.nbytes} bytes")
            if v.dtype.kind == "f" and v.size and not np.isfinite(v).all():
                raise _bad("not_finite", path, "array contains NaN or infinity")
        elif isinstance(v, float):  # float subclasses (numpy float64 is one)
            if not math.isfinite(v):
                raise _bad("not_finite", path, f"{v} is not finite")
        elif isinstance(v, (int, np.integer, np.bool_)):
            continue
        elif isinstance(v, np.floating):
            if not math.isfinite(float(v)):
                raise _bad("not_finite", path, f"{v} is not finite")
        else:
            raise _bad("type", path, f"{type(v).__name__} is not a blackboard value")


# ------------------------------------------------------------------------------ envelope


def new_packer() -> msgpack.Packer:
    """A reusable packer (one per slot: building a packer per record costs more than packing)."""
    return msgpack.Packer(default=_default, use_bin_type=True)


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
        return _unpackb(data, ext_hook=_ext_hook)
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
    if type(inc) is not int or type(seq) is not int or seq < 1 or type(ch) is not int:
        raise RecordError("envelope", f"bad incarnation/seq/channel ({inc!r}, {seq!r}, {ch!r})")
    if ch < 0 or ch > 2:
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
    _check_value(value, limits)
    return writer, inc, born, seq, ts, ch, value


def _check_value(value: Any, limits: Limits) -> None:
    tv = type(value)
    if tv is bytes:
        if len(value) > limits.max_bin_len:
            raise RecordError("too_large", f"value: {len(value)} bytes")
    elif tv is str:
        if len(value) > limits.max_str_len:
            raise RecordError("too_large", f"value: string of {len(value)} characters")
    elif tv is not int and value is not None:
        validate_value(value, limits)


def decode_fields(data: bytes | memoryview, limits: Limits = DEFAULT_LIMITS) -> tuple:
    """:func:`decode` as a plain ``(writer, incarnation, born, seq, t, channel, value)`` tuple."""
    return _fields(_unpack(data, limits), limits)


_NO_ERRORS: tuple[RecordError, ...] = ()


def _entry(entry: Any, last_seq: int, limits: Limits) -> tuple[int, float, Any]:
    """Check one ``[seq, t, value]`` entry of a batch; ``seq`` must follow ``last_seq``."""
    if type(entry) is not list or len(entry) != 3:
        raise RecordError("envelope", "batch entry is not a [seq, t, value] array")
    seq, ts, value = entry
    if type(seq) is not int or seq <= last_seq:
        raise RecordError("envelope", f"batch entry seq {seq!r} does not follow {last_seq}")
    tt = type(ts)
    if tt is not float:
        if tt is not int:
            raise RecordError("envelope", "batch entry timestamp is not a number")
        ts = float(ts)
    if ts - ts != 0:
        raise RecordError("envelope", "batch entry timestamp not finite")
    _check_value(value, limits)
    return seq, ts, value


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
        if type(env) is not list or len(env) != 8 or env[7] is not None:
            raise RecordError("envelope", "blob envelope is not an 8-element array with nil value")
        if len(payload) > limits.max_bin_len:
            raise RecordError("too_large", f"value: {len(payload)} bytes")
        env[7] = payload
        writer, inc, born, seq, ts, ch, value = _fields(env, limits)
        return writer, inc, born, ch, [(seq, ts, value)], _NO_ERRORS
    env = _unpack(payload, limits)
    if type(env) is list and len(env) == 6:
        version, writer, inc, born, ch, entries = env
        # the header is checked as the envelope of a record without value
        writer, inc, born, _, _, ch, _ = _fields(
            [version, writer, inc, born, 1, 0.0, ch, None], limits
        )
        if type(entries) is not list or not entries:
            raise RecordError("envelope", "batch without entries")
        out: list[tuple[int, float, Any]] = []
        errors: list[RecordError] = []
        last = 0
        max_bin, max_str = limits.max_bin_len, limits.max_str_len
        for item in entries:
            # the common entry is checked inline (a burst is hundreds of them); any other goes
            # through _entry, which says what is wrong
            if type(item) is list and len(item) == 3:
                seq, ts, value = item
                tv = type(value)
                if (
                    type(seq) is int
                    and seq > last
                    and type(ts) is float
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
                entry = _entry(item, last, limits)
            except RecordError as exc:
                errors.append(exc)
                continue
            out.append(entry)
            last = entry[0]
        return writer, inc, born, ch, out, errors or _NO_ERRORS
    writer, inc, born, seq, ts, ch, value = _fields(env, limits)
    return writer, inc, born, ch, [(seq, ts, value)], _NO_ERRORS


# ------------------------------------------------------------------------------ fixed layout
#
# Our writers pack a record's envelope in one fixed layout, which any msgpack decoder reads as
# the same 8-element array: ``0x98``, version, the writer name, the incarnation as a uint64
# (``0xcf``), born as a float64 (``0xcb``) -- the *record prefix*, the same for every record of
# a writer incarnation -- then seq as a uint64, t as a float64, the channel as a positive
# fixint, and the value (``0xc0``, nil, for a blob). Packing it is one ``struct`` call, and a
# reader that has seen a writer's prefix once decodes its next records with one ``struct``
# call as well (:class:`SampleDecoder`); anything else takes the general msgpack path.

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
                        and ch <= 2
                        and seq >= 1
                        and t - t == 0.0
                        and len(payload) <= self.limits.max_bin_len
                    ):
                        return writer, inc, born, ch, [(seq, t, payload)], _NO_ERRORS
            elif (
                payload.startswith(prefix)
                and n + _HEAD_LEN < len(payload) <= self.limits.max_record_bytes
            ):
                cf, seq, cb, t, ch = _HEAD.unpack_from(payload, n)
                if cf == 0xCF and cb == 0xCB and ch <= 2 and seq >= 1 and t - t == 0.0:
                    value = _value_at(payload, n + _HEAD_LEN, self.limits)
                    if value is not _UNKNOWN:
                        return writer, inc, born, ch, [(seq, t, value)], _NO_ERRORS
        out = decode_sample(payload, attachment, self.limits)
        writer, inc, born = out[0], out[1], out[2]
        if known is None or known[1:] != (writer, inc, born):
            if 0 <= inc < 1 << 64 and len(self._known) < 1 << 16:
                self._known[key] = (record_prefix(writer, inc, born), writer, inc, born)
        return out


_UNKNOWN = object()


def _value_at(data: bytes, at: int, limits: Limits) -> Any:
    """The value that fills ``data`` from ``at`` on, checked; ``_UNKNOWN`` if it does not."""
    tag = data[at]
    if tag == 0xC4 and len(data) == at + 2 + data[at + 1]:  # bin 8: most small values
        return data[at + 2 :]
    try:
        value = _unpackb(memoryview(data)[at:], ext_hook=_ext_hook)
        _check_value(value, limits)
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
