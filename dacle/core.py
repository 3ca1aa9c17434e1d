"""DacleCore: the whole of DACLE as a pure state machine, ``process(record) -> outputs``.

It decodes and validates the records the node hands it (fire-sensor readings, AIIP measures and
views), rejects and counts bad ones, orders them by *sensing* time through a reorder window
(static alarms allow arbitrary latency, §4.2.1: data later than the window is still fused, just
out of order), feeds the grid (§4.1.2) and the tracker (§4.2), and returns what the node must
publish: alarm states, events and the downsampled grid. No I/O, no clock: replaying the same
records gives the same outputs, which is what makes the node's journal recovery exact.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections import OrderedDict, deque
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import Field
from pydantic.dataclasses import dataclass as pydantic_dataclass

from comets_core import keys
from comets_core.config import (
    STRICT,
    Count,
    NonNegativeReal,
    PositiveReal,
    Real,
    Text,
    parse_document,
)
from comets_core.dem import DEM
from comets_core.messages import (
    Event,
    FireSensorReading,
    Grid,
    Measures,
    MessageError,
    View,
)
from dacle.grid import FireGrid
from dacle.sensor_model import FireSensorModel
from dacle.tracker import AlarmTracker, TrackerConfig


@pydantic_dataclass(frozen=True, config=STRICT)
class DacleConfig:
    """Everything DACLE needs besides the DEM (angles in radians, SI units).

    The schema of DACLE's configuration file (``comets dacle --config``, docs/dacle.md): its
    ``[dacle]`` table holds these fields, ``[dacle.sensor]`` and ``[dacle.tracker]`` the nested
    ones; unknown keys are refused.
    """

    grid_origin: tuple[Real, Real] = Field(
        (0.0, 0.0), description="m ENU (E, N) of the grid's south-west corner"
    )
    grid_shape: tuple[Count, Count] = Field(
        (400, 310), description="cells (rows north, cols east): the paper's 310 × 400 m"
    )
    grid_cell: PositiveReal = Field(1.0, description="m: side of a grid cell")
    grid_threshold: Real = Field(0.7, description="p above which grid cells form an alarm")
    grid_alarm_std: NonNegativeReal = Field(
        8.0,
        description="m: horizontal std added to a grid alarm's covariance (the fire's place in "
        "the sensor's footprint; 0: the region's moments alone, as in the paper)",
    )
    grid_every: Count = Field(1, description="extract grid alarms every N readings")
    grid_publish_period: PositiveReal = Field(
        10.0, description="s of sensing time between published grids"
    )
    grid_downsample: Count = Field(4, description="published grid: one cell per N × N cells")
    sensor: FireSensorModel = Field(
        default_factory=FireSensorModel, description="the fire sensor's P_D/P_F model (§4.1.2)"
    )
    tracker: TrackerConfig = Field(
        default_factory=TrackerConfig, description="the alarm tracker (§4.2)"
    )
    reorder_window: NonNegativeReal = Field(
        2.0, description="s of sensing time a record waits for earlier ones"
    )
    max_future: PositiveReal = Field(
        300.0, description="s: records further ahead of 'now' are rejected"
    )
    known_uavs: tuple[Text, ...] | None = Field(
        None, description="vehicle names accepted (None: any)"
    )
    max_measures: Count = Field(1000, description="measures accepted per frame")

    @classmethod
    def from_mapping(cls, d: dict[str, Any], source: str = "", table: str = "") -> DacleConfig:
        """From a plain mapping (e.g. a TOML table) with nested ``sensor``/``tracker`` tables.

        Raises :class:`comets_core.config.ConfigError` naming ``source``, the table and the key.
        """
        prefix = (table,) if table else ()
        return parse_document(cls, dict(d), source, prefix=prefix)


@dataclass(frozen=True)
class Inbound:
    """One blackboard record: its key (relative to the mission), value, writer and sequence."""

    key: str
    value: Any
    writer: str = ""
    seq: int = -1  # -1: no identity (never deduplicated)
    incarnation: int = 0  # the writer's run: its sequence restarts with a new incarnation

    @property
    def id(self) -> tuple[str, str, int, int]:
        # the blackboard numbers records per slot, so the key is part of the identity
        return (self.key, self.writer, self.incarnation, self.seq)


@dataclass(frozen=True)
class Outbound:
    """One record to publish: key, message dict, and the channel class name."""

    key: str
    value: dict[str, Any]
    channel: str  # "control" | "telemetry"


class SeenIds:
    """The record ids already taken, in bounded memory.

    Per slot run ``(key, writer, incarnation)`` it keeps the highest sequence number and which
    of the last ``window`` numbers below it were taken, as the bits of one integer (bit ``i``:
    ``top - i``): ``window / 8`` bytes per slot run, where a set of numbers took ~60 bytes per
    record (a soak's DACLE grew by 3 MiB filling them). An id more than ``window`` records
    behind the highest counts as seen (the blackboard's replica never delivers a slot's older
    records anyway, so only an offline replay in a scrambled order could tell the difference).

    >>> seen = SeenIds(window=8)
    >>> for q in (1, 2, 5, 20):
    ...     seen.add(("k", "w", 1, q))
    >>> [q for q in range(10, 22) if ("k", "w", 1, q) in seen]
    [10, 11, 12, 20]
    """

    def __init__(self, window: int = 4096) -> None:
        self.window = int(window)
        self._slots: dict[tuple[str, str, int], list[int]] = {}  # run -> [top, taken bits]
        self.n = 0

    def __contains__(self, rid: tuple[str, str, int, int]) -> bool:
        entry = self._slots.get(rid[:3])
        if entry is None:
            return False
        behind = entry[0] - rid[3]
        if behind < 0:
            return False
        return behind >= self.window or bool(entry[1] >> behind & 1)

    def add(self, rid: tuple[str, str, int, int]) -> None:
        run, seq = rid[:3], rid[3]
        self.n += 1
        entry = self._slots.get(run)
        if entry is None:
            self._slots[run] = [seq, 1]
            return
        top, bits = entry
        if seq > top:
            ahead = seq - top
            bits = (bits << ahead | 1) & ((1 << self.window) - 1) if ahead < self.window else 1
            entry[0], entry[1] = seq, bits
        elif top - seq < self.window:
            entry[1] = bits | 1 << (top - seq)

    def runs(self) -> dict[tuple[str, str, int], list[Any]]:
        """Per slot run ``[top, [the numbers taken within the window]]`` (the snapshot's form)."""
        out = {}
        for run, (top, bits) in self._slots.items():
            flags = bin(bits)[:1:-1]  # bit 0 first
            out[run] = [top, [top - i for i, f in enumerate(flags) if f == "1"]]
        return out

    def restore_runs(self, runs: dict[tuple[str, str, int], Any]) -> None:
        """Take back what :meth:`runs` gave (``window`` already set)."""
        self._slots = {}
        for run, (top, taken) in runs.items():
            bits = 0
            for q in taken:
                if 0 <= top - q < self.window:
                    bits |= 1 << (top - q)
            self._slots[tuple(run)] = [int(top), bits]

    def __len__(self) -> int:
        return self.n

    def __setstate__(self, state: dict[str, Any]) -> None:
        # a version-1 (pickle) snapshot kept the numbers taken as a set per slot run
        self.__dict__.update(state)
        if any(not isinstance(e[1], int) for e in self._slots.values()):
            self.restore_runs({run: (top, taken) for run, (top, taken) in self._slots.items()})


def classify(key: str) -> tuple[str, str, str] | None:
    """``(kind, uav, cam)`` of a key DACLE consumes, or None."""
    parts = key.split("/")
    if len(parts) == 3 and parts[0] == "uav" and parts[2] == "firesensor":
        return ("reading", parts[1], "")
    if len(parts) == 4 and parts[0] == "aiip" and parts[3] in ("measures", "view"):
        return ("measures" if parts[3] == "measures" else "view", parts[1], parts[2])
    return None


class DacleCore:
    """DACLE's state machine (module docstring). Picklable: the node snapshots it whole."""

    def __init__(self, config: DacleConfig | None = None, dem: DEM | None = None) -> None:
        self.config = cfg = config or DacleConfig()
        heights: float | np.ndarray = 0.0
        if dem is not None:
            rows, cols = cfg.grid_shape
            e = cfg.grid_origin[0] + (np.arange(cols) + 0.5) * cfg.grid_cell
            n = cfg.grid_origin[1] + (np.arange(rows) + 0.5) * cfg.grid_cell
            h = dem.height(e[None, :], n[:, None])
            heights = np.where(np.isfinite(h), h, np.nanmean(h) if np.any(np.isfinite(h)) else 0)
        self.grid = FireGrid(
            cfg.grid_origin,
            cfg.grid_shape,
            cfg.grid_cell,
            heights,
            cfg.sensor,
            threshold=cfg.grid_threshold,
            alarm_std=cfg.grid_alarm_std,
        )
        self.tracker = AlarmTracker(cfg.tracker, dem)
        self.seen = SeenIds()
        self.counts: dict[str, int] = {}
        self.errors: deque[str] = deque(maxlen=50)
        self.n_events = 0  # events emitted so far (the node's publication marker)
        self._heap: list[tuple[float, str, int, int, str, Any]] = []
        self._order = itertools.count()
        self._watermark = -math.inf  # latest sensing time accepted
        self._released = -math.inf  # latest sensing time processed
        self._pending_views: OrderedDict[tuple[str, str, int], View] = OrderedDict()
        self._frames_done: OrderedDict[tuple[str, str, int], set[int]] = OrderedDict()
        self._readings = 0
        self._last_grid_pub = -math.inf
        self._grid_dirty = False

    # ------------------------------------------------------------------ bookkeeping

    def count(self, what: str, n: int = 1) -> None:
        """Add ``n`` to the counter ``what`` (shown by :meth:`stats`)."""
        self.counts[what] = self.counts.get(what, 0) + n

    def _reject(self, reason: str, detail: str) -> list[Outbound]:
        self.count(f"rejected:{reason}")
        self.errors.append(f"{reason}: {detail}")
        return []

    @property
    def fused_until(self) -> float:
        """Latest sensing time fused (−inf before any): what free-running progress reports."""
        return self._released

    @property
    def rejected(self) -> int:
        return sum(v for k, v in self.counts.items() if k.startswith("rejected:"))

    # ------------------------------------------------------------------ input

    def process(self, rec: Inbound, now: float | None = None) -> list[Outbound]:
        """Validate one record, buffer it, and process whatever the reorder window releases.

        ``now`` is the mission time (the simulator's clock); without it the latest accepted
        sensing time is the reference for the "far in the future" test.
        """
        if rec.seq >= 0 and rec.id in self.seen:
            self.count("duplicate")
            return []
        kind = classify(rec.key)
        if kind is None:
            return self._reject("unknown_key", rec.key)
        what, uav, cam = kind
        try:
            msg: Any
            if what == "reading":
                msg = FireSensorReading.from_dict(rec.value)
            elif what == "measures":
                msg = Measures.from_dict(rec.value)
            else:
                msg = View.from_dict(rec.value)
        except MessageError as exc:
            return self._reject(f"invalid_{what}", f"{rec.key}: {exc}")
        except Exception as exc:  # noqa: BLE001 - a malformed record must never stop DACLE
            return self._reject(f"invalid_{what}", f"{rec.key}: {type(exc).__name__}: {exc}")
        if msg.uav != uav or (cam and msg.cam != cam):
            return self._reject(
                "key_mismatch", f"{rec.key} carries {msg.uav}/{getattr(msg, 'cam', '')}"
            )
        known = self.config.known_uavs
        if known is not None and msg.uav not in known:
            return self._reject("unknown_uav", f"{rec.key}: {msg.uav!r}")
        ref = now if now is not None else self._watermark
        if math.isfinite(ref) and msg.t > ref + self.config.max_future:
            return self._reject(
                "future", f"{rec.key}: t={msg.t} > {ref} + {self.config.max_future}"
            )
        if what == "measures":
            if len(msg.measures) > self.config.max_measures:
                return self._reject("too_many_measures", f"{rec.key}: {len(msg.measures)}")
            if msg.pd <= msg.pf:
                return self._reject("uninformative_pd_pf", f"{rec.key}: pd={msg.pd} <= pf={msg.pf}")
        if what == "view" and (msg.pd <= msg.pf or msg.max_range <= 0):
            return self._reject("bad_view", f"{rec.key}: pd/pf or max_range")
        if rec.seq >= 0:
            self.seen.add(rec.id)
        self.count(f"accepted:{what}")
        if msg.t < self._released:
            self.count("late")  # older than data already fused: still fused (§4.2.1)
        if what == "view":
            k = (msg.uav, msg.cam, msg.frame_seq)
            self._pending_views[k] = msg
            while len(self._pending_views) > 1000:
                self._pending_views.popitem(last=False)
                self.count("view_without_measures")
        # ties in sensing time go by key and sequence, not arrival: the same records in any
        # arrival order are fused in the same order (reproducible runs and replays)
        heapq.heappush(self._heap, (msg.t, rec.key, rec.seq, next(self._order), what, msg))
        self._watermark = max(self._watermark, msg.t)
        return self._release(self._watermark - self.config.reorder_window)

    def drain(self) -> list[Outbound]:
        """Process everything buffered up to the latest sensing time (the node calls this when
        its input has been quiet for a reorder window of wall time)."""
        return self._release(self._watermark)

    def flush(self) -> list[Outbound]:
        """Process everything still waiting in the reorder window (end of a replay)."""
        out = self._release(math.inf)
        return out + self.grid_output(force=True)

    def _release(self, until: float) -> list[Outbound]:
        events: list[Event] = []
        while self._heap and self._heap[0][0] <= until:
            t, _key, _seq, _, what, msg = heapq.heappop(self._heap)
            self._released = max(self._released, t)
            if what == "reading":
                events += self._on_reading(msg)
            elif what == "measures":
                events += self._on_measures(msg)
            else:
                events += self._on_view(msg)
        return self._outputs(events)

    # ------------------------------------------------------------------ processing

    def _on_reading(self, r: FireSensorReading) -> list[Event]:
        self.grid.update(r)
        self._grid_dirty = True
        self._readings += 1
        if self._readings % max(self.config.grid_every, 1):
            return []
        alarms = self.grid.alarms(r.t)
        present = {a.id for a in alarms}
        stale = {}
        for gid, comp in self.tracker.grid_components().items():
            if gid not in present:
                stale[gid] = self._grid_p_at(comp.position)
        return self.tracker.update_grid(r.t, alarms, stale, source=f"{r.uav}/firesensor")

    def _grid_p_at(self, pos: np.ndarray) -> float:
        g = self.grid
        j = int(np.clip((pos[0] - g.origin[0]) // g.cell, 0, g.shape[1] - 1))
        i = int(np.clip((pos[1] - g.origin[1]) // g.cell, 0, g.shape[0] - 1))
        return float(g.p[max(i - 1, 0) : i + 2, max(j - 1, 0) : j + 2].mean())

    def _on_measures(self, m: Measures) -> list[Event]:
        k = (m.uav, m.cam, m.frame_seq)
        view = self._pending_views.pop(k, None)
        x = np.array([f.position for f in m.measures]).reshape(-1, 3)
        C = np.array([f.cov for f in m.measures]).reshape(-1, 3, 3)
        area = np.array([f.area_px for f in m.measures], dtype=np.float64)
        events, associated = self.tracker.process_frame(
            m.t, m.uav, m.cam, m.pd, m.pf, x, C, view, area_px=area
        )
        self.count("frames")
        if view is None:
            self._frames_done[k] = associated
            while len(self._frames_done) > 1000:
                self._frames_done.popitem(last=False)
        return events

    def _on_view(self, v: View) -> list[Event]:
        k = (v.uav, v.cam, v.frame_seq)
        if k in self._frames_done and k in self._pending_views:
            # its measures were fused before it arrived: eq. 12 now, on the others
            self._pending_views.pop(k)
            return self.tracker.apply_view(v, self._frames_done.pop(k))
        return []  # still waiting for its measures (consumed in _on_measures)

    # ------------------------------------------------------------------ output

    def _outputs(self, events: list[Event]) -> list[Outbound]:
        out = [Outbound(keys.DACLE_EVENTS, e.to_dict(), "control") for e in events]
        self.n_events += len(events)
        for tid in sorted(self.tracker.changed):
            alarm = self.tracker.tracks[tid].to_alarm()
            out.append(Outbound(keys.dacle_alarm(tid), alarm.to_dict(), "control"))
        self.tracker.changed.clear()
        return out + self.grid_output()

    def grid_output(self, force: bool = False) -> list[Outbound]:
        """The downsampled grid, if it changed and its publication period has passed."""
        if not self._grid_dirty:
            return []
        t = self._released
        if not force and t - self._last_grid_pub < self.config.grid_publish_period:
            return []
        self._last_grid_pub = t
        self._grid_dirty = False
        f = self.config.grid_downsample
        msg = Grid(
            t=float(t),
            origin=np.asarray(self.grid.origin, dtype=np.float64),
            resolution=self.grid.cell * f,
            probabilities=self.grid.downsample(f).astype(np.float32),
        )
        return [Outbound(keys.DACLE_GRID, msg.to_dict(), "telemetry")]

    def alarm_outputs(self) -> list[Outbound]:
        """The current state of every alarm (republished after a restart)."""
        return [
            Outbound(keys.dacle_alarm(a.id), a.to_dict(), "control") for a in self.tracker.alarms()
        ]

    def stats(self) -> dict[str, Any]:
        return {
            "counts": dict(self.counts),
            "rejected": self.rejected,
            "buffered": len(self._heap),
            "alarms": len(self.tracker.tracks),
            "events": self.n_events,
            "recent_errors": list(self.errors)[-5:],
        }
