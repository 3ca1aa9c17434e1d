"""DACLE's snapshot and journal entries as plain, versioned data (msgpack), not pickles.

A snapshot is one msgpack document::

    {"format": "comets-dacle-snapshot", "format_version": 4,
     "segment": n, "published": events published,
     "config": DacleConfig fields, "dem": DEM fields or None,
     "core": DacleCore state, "grid": FireGrid state, "tracker": AlarmTracker state,
     "seen": SeenIds state}

Each ``*_STATE`` tuple below names the attributes a snapshot carries; everything else of those
objects is rebuilt from the configuration and the DEM by their constructors (a test checks that
every attribute is one or the other, so new state cannot be forgotten). Values are plain msgpack
types plus a few tagged forms: ``{"$nd": [dtype, shape, bytes]}`` (a numpy array, dtypes of
:data:`ARRAY_DTYPES` only), ``{"$tuple": [...]}``, ``{"$set": [...]}``, ``{"$map": [[k, v], ...]}``
(every dict, so keys keep their types) and ``{"$rec": name, "f": {...}}`` for the records of
:data:`RECORDS` (dataclasses, restored by their declared fields). Nothing in a snapshot names
code to run: a state folder written by someone else can corrupt DACLE's state, not take over
the process.

Format versions: 1 was a pickle of the whole :class:`~dacle.core.DacleCore` (until this format);
:func:`load_legacy_pickle` still reads one, with an unpickler that resolves only DACLE's own
state classes and numpy's array rebuilding, so a state folder survives the upgrade (and
:func:`complete_legacy_core` adds the state added since). 2 lacked the tracker's measured
extents; :data:`MIGRATIONS` turns a version-n document into a version n+1 one, so a version-2
document still restores.
"""

from __future__ import annotations

import dataclasses
import io
import itertools
import math
import pickle
from collections import OrderedDict, deque
from collections.abc import Callable
from typing import Any

import msgpack
import numpy as np

from comets_core.dem import DEM
from comets_core.messages import FireSensorReading, Measures, View
from dacle.core import DacleConfig, DacleCore, Inbound, SeenIds
from dacle.grid import GridAlarm
from dacle.track import GridComponent, Look, Track

FORMAT = "comets-dacle-snapshot"
FORMAT_VERSION = 4
#: The version-1 format: a pickle of {"core": DacleCore, "segment": n, "published": n}.
LEGACY_PICKLE_VERSION = 1

#: Attributes a snapshot carries, per object (the rest is rebuilt by the constructor).
CORE_STATE = (
    "counts",
    "errors",
    "n_events",
    "_heap",
    "_order",
    "_watermark",
    "_released",
    "_pending_views",
    "_frames_done",
    "_readings",
    "_last_grid_pub",
    "_grid_dirty",
)
GRID_STATE = ("p", "_ids", "_next_id", "n_updates", "_relabel", "_cache")
TRACKER_STATE = (
    "tracks",
    "_grid_tracks",
    "_next_id",
    "changed",
    "hidden",
    "counts",
    "_extent",
    "_cameras",
)
SEEN_STATE = ("window", "_slots", "n")
#: Attributes rebuilt from the configuration and the DEM (or holding the parts above).
CORE_DERIVED = ("config", "grid", "tracker", "seen")
GRID_DERIVED = (
    "origin",
    "shape",
    "cell",
    "heights",
    "_h_min",
    "_h_max",
    "model",
    "p_min",
    "p_max",
    "threshold",
    "height_sigma",
    "alarm_std",
    "e",
    "n",
)
TRACKER_DERIVED = ("config", "dem")

#: The dataclass records a snapshot or a journal entry may hold, by name.
RECORDS: dict[str, type] = {
    "Track": Track,
    "Look": Look,
    "GridComponent": GridComponent,
    "GridAlarm": GridAlarm,
    "Inbound": Inbound,
}
#: Messages in the reorder window, by the core's kind of record.
MESSAGES: dict[str, Any] = {"reading": FireSensorReading, "measures": Measures, "view": View}
#: Array dtypes a snapshot or journal entry may hold (those a blackboard record can carry).
ARRAY_DTYPES = frozenset(
    np.dtype(t).str
    for t in ("bool", "int8", "int16", "int32", "int64", "uint8", "uint16", "uint32", "uint64")
    + ("float16", "float32", "float64", ">i2", ">i4", ">i8", ">u2", ">u4", ">u8", ">f4", ">f8")
)


#: Version n → a function turning a version-n document into a version n+1 one.
def _v2_to_v3(doc: dict[str, Any]) -> dict[str, Any]:
    """Version 3 adds the tracker's measured extents (none known for a version-2 state)."""
    tracker = dict(decode_map(doc["tracker"]))
    tracker["_extent"] = encode({})
    return {**doc, "tracker": tracker, "format_version": 3}


def _v3_to_v4(doc: dict[str, Any]) -> dict[str, Any]:
    """Version 4 adds the vehicles' cameras (learned again from the next frames)."""
    tracker = dict(decode_map(doc["tracker"]))
    tracker["_cameras"] = encode({})
    return {**doc, "tracker": tracker, "format_version": 4}


MIGRATIONS: dict[int, Callable[[dict[str, Any]], dict[str, Any]]] = {2: _v2_to_v3, 3: _v3_to_v4}


def complete_legacy_core(core: DacleCore) -> DacleCore:
    """A version-1 (pickled) core with the state added since (none of it known then)."""
    if not hasattr(core.tracker, "_extent"):
        core.tracker._extent = {}
    if not hasattr(core.tracker, "_cameras"):
        core.tracker._cameras = {}
    return core


class SnapshotError(ValueError):
    """A snapshot or journal entry that cannot be restored (the message says why)."""


# ----------------------------------------------------------------------------- plain values


def encode(value: Any) -> Any:
    """``value`` as plain msgpack data (tagged forms: module docstring)."""
    if value is None or isinstance(value, (bool, int, float, str, bytes)):
        return value
    if isinstance(value, np.ndarray):
        dt = value.dtype.str
        if dt not in ARRAY_DTYPES:
            raise SnapshotError(f"arrays of dtype {value.dtype} are not snapshotted")
        return {"$nd": [dt, list(value.shape), np.ascontiguousarray(value).tobytes()]}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (list, deque)):
        return [encode(v) for v in value]
    if isinstance(value, tuple):
        return {"$tuple": [encode(v) for v in value]}
    if isinstance(value, (set, frozenset)):
        return {"$set": [encode(v) for v in sorted(value, key=repr)]}
    if isinstance(value, dict):
        return {"$map": [[encode(k), encode(v)] for k, v in value.items()]}
    name = type(value).__name__
    if dataclasses.is_dataclass(value) and RECORDS.get(name) is type(value):
        fields = {f.name: encode(getattr(value, f.name)) for f in dataclasses.fields(value)}
        return {"$rec": name, "f": fields}
    raise SnapshotError(f"{name} is not part of DACLE's snapshot format")


def decode(data: Any) -> Any:
    """The inverse of :func:`encode` (dicts come back as dicts, lists as lists)."""
    if isinstance(data, list):
        return [decode(v) for v in data]
    if not isinstance(data, dict):
        return data
    if len(data) == 1 and "$nd" in data:
        dt, shape, raw = data["$nd"]
        if dt not in ARRAY_DTYPES:
            raise SnapshotError(f"array dtype {dt!r} not allowed")
        arr = np.frombuffer(raw, dtype=np.dtype(dt))
        if arr.size != math.prod(shape):
            raise SnapshotError(f"array of shape {shape} with {arr.size} values")
        return arr.reshape(shape).copy()
    if len(data) == 1 and "$tuple" in data:
        return tuple(decode(v) for v in data["$tuple"])
    if len(data) == 1 and "$set" in data:
        return {decode(v) for v in data["$set"]}
    if len(data) == 1 and "$map" in data:
        return {decode(k): decode(v) for k, v in data["$map"]}
    if set(data) == {"$rec", "f"}:
        cls = RECORDS.get(data["$rec"])
        if cls is None:
            raise SnapshotError(f"unknown record type {data['$rec']!r}")
        fields = {k: decode(v) for k, v in decode_map(data["f"]).items()}
        declared = {f.name for f in dataclasses.fields(cls) if f.init}
        if set(fields) != declared:
            raise SnapshotError(
                f"{cls.__name__}: snapshot fields {sorted(fields)} differ from the declared "
                f"{sorted(declared)} (a format change needs a migration)"
            )
        return cls(**fields)
    raise SnapshotError(f"unknown tagged value with keys {sorted(data)}")


def decode_map(data: Any) -> dict[str, Any]:
    """A plain str-keyed msgpack map (record fields, the document's top level)."""
    if not isinstance(data, dict):
        raise SnapshotError(f"expected a map, got {type(data).__name__}")
    return data


def dumps(doc: dict[str, Any]) -> bytes:
    return msgpack.packb(doc, use_bin_type=True)


def loads(data: bytes) -> Any:
    try:
        return msgpack.unpackb(data, raw=False, strict_map_key=False)
    except Exception as exc:  # noqa: BLE001 - any malformed input is one error
        raise SnapshotError(f"not a msgpack document ({type(exc).__name__}: {exc})") from None


# ----------------------------------------------------------------------------- the core


def _take(obj: Any, names: tuple[str, ...]) -> dict[str, Any]:
    return {name: encode(getattr(obj, name)) for name in names}


def snapshot_document(core: DacleCore, *, segment: int, published: int) -> dict[str, Any]:
    """The current-version snapshot of ``core`` (module docstring)."""
    # the arrival counter: read its next value and carry on from it (no number is skipped)
    order = next(core._order)
    core._order = itertools.count(order)
    plain = [n for n in CORE_STATE if n not in ("_heap", "_pending_views", "_order")]
    state = _take(core, tuple(plain))
    state["_order"] = order
    # buffered messages travel as their message dicts (comets_core.messages formats)
    state["_heap"] = encode([(*entry[:5], entry[5].to_dict()) for entry in core._heap])
    state["_pending_views"] = encode({k: v.to_dict() for k, v in core._pending_views.items()})
    dem = core.tracker.dem
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "segment": int(segment),
        "published": int(published),
        "config": encode(dataclasses.asdict(core.config)),
        "dem": None if dem is None else encode({f: getattr(dem, f) for f in _DEM_FIELDS}),
        "core": state,
        "grid": _take(core.grid, GRID_STATE),
        "tracker": _take(core.tracker, TRACKER_STATE),
        "seen": {**_take(core.seen, ("window", "n")), "_slots": encode(core.seen.runs())},
    }


_DEM_FIELDS = ("heights", "origin", "resolution", "height_std", "utm_origin", "utm_zone")


def restore_core(doc: dict[str, Any]) -> tuple[DacleCore, int, int]:
    """``(core, segment, published)`` from a snapshot document of any known version."""
    doc = decode_map(doc)
    if doc.get("format") != FORMAT:
        raise SnapshotError(f"not a DACLE snapshot (format {doc.get('format')!r})")
    version = doc.get("format_version")
    while version in MIGRATIONS:
        doc = MIGRATIONS[version](doc)
        version = doc.get("format_version")
    if version != FORMAT_VERSION:
        raise SnapshotError(
            f"snapshot format version {version!r}; this DACLE reads 1 to {FORMAT_VERSION}"
        )
    try:
        config = DacleConfig.from_mapping(decode(doc["config"]), "snapshot", "config")
        dem_fields = decode(doc["dem"])
        dem = None if dem_fields is None else DEM(**dem_fields)
        core = DacleCore(config, dem)
        _put(core, decode_map(doc["core"]), CORE_STATE)
        _put(core.grid, decode_map(doc["grid"]), GRID_STATE)
        _put(core.tracker, decode_map(doc["tracker"]), TRACKER_STATE)
        _put(core.seen, decode_map(doc["seen"]), SEEN_STATE)
        return core, int(doc["segment"]), int(doc["published"])
    except (KeyError, TypeError) as exc:
        raise SnapshotError(f"incomplete snapshot ({type(exc).__name__}: {exc})") from None


def _put(obj: Any, state: dict[str, Any], names: tuple[str, ...]) -> None:
    missing = set(names) - set(state)
    if missing:
        raise SnapshotError(f"{type(obj).__name__}: snapshot lacks {sorted(missing)}")
    for name in names:
        setattr(obj, name, _restore_value(obj, name, decode(state[name])))


def _restore_value(obj: Any, name: str, value: Any) -> Any:
    """The few attributes whose container type matters beyond plain data."""
    if isinstance(obj, DacleCore):
        if name == "errors":
            return deque(value, maxlen=obj.errors.maxlen)
        if name == "_order":
            return itertools.count(int(value))
        if name == "_heap":  # (t, key, seq, order, kind, message); already a heap, in order
            return [(*entry[:5], _message(entry[4], entry[5])) for entry in value]
        if name == "_pending_views":
            return OrderedDict((k, _message("view", v)) for k, v in value.items())
        if name == "_frames_done":
            return OrderedDict(value)
    if isinstance(obj, SeenIds) and name == "_slots":  # its bits, from the numbers taken
        restored = SeenIds(obj.window)
        restored.restore_runs(value)
        return restored._slots
    return value


def _message(kind: str, value: Any) -> Any:
    cls = MESSAGES.get(kind)
    if cls is None:
        raise SnapshotError(f"unknown kind of buffered record {kind!r}")
    return cls.from_dict(value) if isinstance(value, dict) else value


# ----------------------------------------------------------------------------- version 1


class _StateUnpickler(pickle.Unpickler):
    """Resolves only what a version-1 snapshot (a pickled DacleCore) holds."""

    ALLOWED_MODULES = ("dacle.", "comets_core.")
    ALLOWED = {
        ("builtins", "set"),
        ("builtins", "frozenset"),
        ("builtins", "slice"),
        ("builtins", "complex"),
        ("builtins", "getattr"),
        ("collections", "OrderedDict"),
        ("collections", "deque"),
        ("itertools", "count"),
        ("copyreg", "_reconstructor"),
        ("builtins", "object"),
        ("numpy", "dtype"),
        ("numpy", "ndarray"),
        ("numpy.core.multiarray", "_reconstruct"),
        ("numpy._core.multiarray", "_reconstruct"),
        ("numpy.core.multiarray", "scalar"),
        ("numpy._core.multiarray", "scalar"),
        ("numpy._core.numeric", "_frombuffer"),
        ("numpy.core.numeric", "_frombuffer"),
    }

    #: Classes that moved since version 1 was written: (module then, name) -> module now.
    MOVED = {
        ("dacle.tracker", "Track"): "dacle.track",
        ("dacle.tracker", "Look"): "dacle.track",
        ("dacle.tracker", "GridComponent"): "dacle.track",
    }

    def find_class(self, module: str, name: str) -> Any:
        module = self.MOVED.get((module, name), module)
        if (module, name) in self.ALLOWED:
            return super().find_class(module, name)
        if module.startswith(self.ALLOWED_MODULES) and name[:1].isupper():
            cls = super().find_class(module, name)
            if isinstance(cls, type):  # a class of DACLE's state, not a function
                return cls
        raise SnapshotError(f"version-1 snapshot names {module}.{name}: refused")


def load_legacy_pickle(data: bytes) -> Any:
    """A version-1 (pickle) snapshot or journal entry, read without running foreign code."""
    try:
        return _StateUnpickler(io.BytesIO(data)).load()
    except SnapshotError:
        raise
    except Exception as exc:  # noqa: BLE001 - a corrupt legacy file is one error
        raise SnapshotError(f"unreadable version-1 data ({type(exc).__name__}: {exc})") from None


def is_legacy_pickle(data: bytes) -> bool:
    """Pickles (protocol 2 and later) start with the PROTO opcode; msgpack maps never do."""
    return data[:1] == b"\x80"
