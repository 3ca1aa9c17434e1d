"""Blackboard values: what may travel, numpy arrays as a msgpack ext type, and their checks.

A value is nil, bool, int (64-bit), float, str, bytes, a list, a map with str keys, or a numpy
array (msgpack ext type 1 whose data is ``msgpack([dtype_str, [shape...], bin])``, C order,
``dtype_str`` as numpy writes it, e.g. ``"<f8"``, ``"|u1"``).

Checks (on write, and on decode by :mod:`blackboard.envelope`): only those types; floats and
float arrays finite; map keys strings; nesting depth, string, bin and array sizes bounded by
:class:`Limits`; an array's byte length equals its dtype and shape. Field names mean nothing
here: what a field must hold is the application's, checked by validators it registers
(``Blackboard.register_validator``). Failures raise
:class:`~blackboard.errors.RecordError` carrying a short machine ``reason`` and a message that
names the field.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import msgpack
import numpy as np

from blackboard.errors import RecordError

EXT_NDARRAY = 1
#: msgpack ext type of the value of a deletion's envelope (no data): see :data:`DELETED`
EXT_DELETED = 2


class _Deleted:
    """The value of a deletion's envelope: the slot's writer deleted the slot."""

    __slots__ = ()

    def __repr__(self) -> str:
        return "DELETED"


#: what the decoder returns for the value of a deletion (never a value of a record)
DELETED = _Deleted()
#: the packed value of a deletion: ext 8 of type 2, no data
DELETED_PACKED = b"\xc7\x00\x02"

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
    max_batch_entries: int = 4096  # records in one batch sample (a writer sends <= 512)
    max_slots: int = 1 << 16  # slots held of writers that are not alive (a live one: no bound)
    forget_after: float = 600.0  # s: a slot of a writer not alive, unwritten this long, goes


DEFAULT_LIMITS = Limits()

#: msgpack integers: int64 and uint64
INT_MIN, UINT_MAX = -(1 << 63), (1 << 64) - 1


def default(obj: Any) -> Any:
    """msgpack's ``default`` hook: an array as ext type 1, numpy scalars and tuples as plain."""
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


def ext_hook(limits: Limits) -> Callable[[int, bytes], Any]:
    """The msgpack ``ext_hook`` that decodes arrays within ``limits`` (one per limits)."""
    if limits is DEFAULT_LIMITS:  # the common case, without hashing the limits
        return _DEFAULT_HOOK
    return _ext_hook_for(limits)


@functools.lru_cache(maxsize=16)
def _ext_hook_for(limits: Limits) -> Callable[[int, bytes], Any]:
    max_ndim = limits.max_ndim

    def hook(code: int, data: bytes) -> Any:
        return _ndarray(code, data, max_ndim)

    return hook


def _ndarray(code: int, data: bytes, max_ndim: int) -> Any:
    if code == EXT_DELETED and not data:
        return DELETED  # a value check refuses it anywhere but in a deletion's envelope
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
        or len(shape) > max_ndim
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


_DEFAULT_HOOK = _ext_hook_for(DEFAULT_LIMITS)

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
        else:  # (a DELETED marker too: it is no value)
            raise _bad("type", path, f"{type(v).__name__} is not a blackboard value")


def check_value(value: Any, limits: Limits) -> None:
    """:func:`validate_value` with a shortcut for the top-level values most records carry."""
    tv = type(value)
    if tv is bytes:
        if len(value) > limits.max_bin_len:
            raise RecordError("too_large", f"value: {len(value)} bytes")
    elif tv is str:
        if len(value) > limits.max_str_len:
            raise RecordError("too_large", f"value: string of {len(value)} characters")
    elif tv is not int and value is not None:
        validate_value(value, limits)
