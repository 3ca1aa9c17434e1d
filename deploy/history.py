"""A mission's history, as the launcher's monitor collects it for the report and ``evaluate``.

Plain arrays in world ENU metres, gathered from the blackboard's records (so the same history
can be rebuilt from a replayed recording). Every part is bounded, however long the mission
runs (a soak runs for hours): a list is halved once it is full (:func:`thin_history`), so it
covers the whole mission at a coarser step; a vehicle's positions are packed in one array
(:class:`Trajectory`); and when the fire sensor's belief last changed at each cell is kept in
one array (:class:`GridChanges`), not in the grid snapshots.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: Most entries a history list keeps (:func:`thin_history`): grid snapshots (~31 kB each on
#: Lousã, one per 10 s of sensing; the report draws 4 of them), and one alarm's samples.
GRIDS_KEPT = 64
ALARM_SAMPLES_KEPT = 1024
#: Most positions a :class:`Trajectory` keeps (24 bytes each).
POSES_KEPT = 20000


@dataclass
class GridSnapshot:
    t: float
    probabilities: np.ndarray  # (rows, cols), row 0 at the south edge
    origin: tuple[float, float]  # E, N of the grid's south-west corner (m)
    resolution: float  # m per cell


@dataclass
class AlarmSample:
    t: float
    position: np.ndarray
    cov: np.ndarray
    p: float
    status: str


@dataclass
class Terrain:
    """The DEM for the map's hillshade (``comets_core.dem.DEM`` convention: row 0 south)."""

    heights: np.ndarray
    origin: tuple[float, float]  # E, N of node (0, 0) (m)
    resolution: float  # m between nodes

    @property
    def extent(self) -> tuple[float, float, float, float]:
        rows, cols = self.heights.shape
        e0, n0 = self.origin
        return (e0, e0 + (cols - 1) * self.resolution, n0, n0 + (rows - 1) * self.resolution)


def thin_history(
    items: list[Any], cap: int, keep: Callable[[Any, Any], bool] | None = None
) -> None:
    """Halve ``items`` in place once it holds more than ``cap``: every other entry goes, but the
    first, the last, and each one that ``keep(previous, entry)`` marks (a status change) stay.
    A history then covers the whole of a long mission (a soak) at a coarser step, in bounded
    memory: the launcher grew by 21 MiB over 30 minutes of observation before, all of it grids.

    >>> xs = list(range(10))
    >>> thin_history(xs, cap=8)
    >>> xs
    [0, 2, 4, 6, 8, 9]
    """
    if len(items) <= cap:
        return
    last = len(items) - 1
    kept = [
        x
        for i, x in enumerate(items)
        if i % 2 == 0 or i == last or (keep is not None and keep(items[i - 1], x))
    ]
    items[:] = kept


def _status_changed(before: AlarmSample, sample: AlarmSample) -> bool:
    return before.status != sample.status


class Trajectory:
    """One vehicle's positions, packed in one ``(n, 3)`` float array: at most ``cap``, halved
    (every other one, the last kept) when full. A position as its own small array costs
    ~130 bytes; here it costs 24.

    >>> tr = Trajectory(cap=4)
    >>> for k in range(6):
    ...     tr.append((float(k), 0.0, 100.0))
    >>> tr.points[:, 0].tolist()
    [0.0, 2.0, 4.0, 5.0]
    """

    def __init__(self, cap: int = POSES_KEPT) -> None:
        self.cap = int(cap)
        self._xyz = np.empty((min(self.cap, 256) + 1, 3))
        self._n = 0

    def append(self, position: Any) -> None:
        if self._n == len(self._xyz):
            if self._n > self.cap:
                keep = np.r_[np.arange(0, self._n - 1, 2), self._n - 1]
                self._n = len(keep)
                self._xyz[: self._n] = self._xyz[keep]
            else:
                grown = np.empty((min(2 * len(self._xyz), self.cap + 1), 3))
                grown[: self._n] = self._xyz[: self._n]
                self._xyz = grown
        self._xyz[self._n] = np.asarray(position, dtype=float)[:3]
        self._n += 1

    @property
    def points(self) -> np.ndarray:
        """The positions kept, oldest first (a view: copy it to keep it)."""
        return self._xyz[: self._n]

    def __len__(self) -> int:
        return self._n


class GridChanges:
    """When the fire sensor's belief last changed at each cell of the grid (NaN: never since
    the first snapshot), and when it last stood above the alarm threshold. Kept from every
    snapshot as it comes, so that thinning the snapshots themselves loses nothing of it. A grid
    of another shape or place starts it anew.

    ``threshold`` is the grid's alarm threshold (``DacleConfig.grid_threshold``, default 0.7).

    >>> ch = GridChanges()
    >>> for t, v in ((0.0, 0.5), (10.0, 0.5), (20.0, 0.7), (30.0, 0.7)):
    ...     ch.add(GridSnapshot(t, np.full((2, 2), v), (0.0, 0.0), 5.0))
    >>> ch.last_change((1.0, 1.0)), ch.last_change((50.0, 1.0)), ch.last_above((1.0, 1.0))
    (20.0, None, 30.0)
    """

    def __init__(self, threshold: float = 0.7) -> None:
        self.threshold = float(threshold)
        self._last: GridSnapshot | None = None
        self._changed_at: np.ndarray | None = None
        self._above_at: np.ndarray | None = None

    def add(self, snapshot: GridSnapshot) -> None:
        prev = self._last
        if prev is None or not self._same_cells(prev, snapshot):
            self._changed_at = np.full(snapshot.probabilities.shape, np.nan)
            self._above_at = np.full(snapshot.probabilities.shape, np.nan)
        else:
            moved = np.abs(snapshot.probabilities - prev.probabilities) > 1e-6
            self._changed_at[moved] = snapshot.t
        self._above_at[snapshot.probabilities >= self.threshold - 1e-9] = snapshot.t
        self._last = snapshot

    def last_change(self, position: Any) -> float | None:
        """The last time the belief changed at the cell under ``position`` (E, N), or ``None``
        (never, outside the grid, or no grid yet)."""
        return self._at(self._changed_at, position)

    def last_above(self, position: Any) -> float | None:
        """The last time the belief at the cell under ``position`` stood at or above the
        threshold, or ``None``."""
        return self._at(self._above_at, position)

    def _at(self, changed: np.ndarray | None, position: Any) -> float | None:
        g = self._last
        if g is None or changed is None:
            return None
        col = int((position[0] - g.origin[0]) // g.resolution)
        row = int((position[1] - g.origin[1]) // g.resolution)
        rows, cols = changed.shape
        if not (0 <= row < rows and 0 <= col < cols) or np.isnan(changed[row, col]):
            return None
        return float(changed[row, col])

    @staticmethod
    def _same_cells(a: GridSnapshot, b: GridSnapshot) -> bool:
        return (
            a.probabilities.shape == b.probabilities.shape
            and tuple(a.origin) == tuple(b.origin)
            and a.resolution == b.resolution
        )


@dataclass
class MissionHistory:
    """What the report draws and ``evaluate`` scores: the mission's evolution, in world ENU
    metres, each part bounded (module docstring)."""

    true_fires: list[np.ndarray] = field(default_factory=list)
    grids: list[GridSnapshot] = field(default_factory=list)
    grid_changes: GridChanges = field(default_factory=GridChanges)
    alarms: dict[int, list[AlarmSample]] = field(default_factory=dict)
    trajectories: dict[str, Trajectory] = field(default_factory=dict)
    frames: list[tuple[str, np.ndarray]] = field(default_factory=list)  # (caption, RGB image)
    mosaic: np.ndarray | None = None
    mosaic_gsd: float | None = None  # m per mosaic pixel on the ground (scale bar)
    terrain: Terrain | None = None
    area: tuple[float, float, float, float] | None = None  # E min, E max, N min, N max

    def add_alarm(self, alarm_id: int, sample: AlarmSample) -> None:
        samples = self.alarms.setdefault(alarm_id, [])
        samples.append(sample)
        thin_history(samples, ALARM_SAMPLES_KEPT, _status_changed)

    def add_grid(self, snapshot: GridSnapshot) -> None:
        self.grid_changes.add(snapshot)
        self.grids.append(snapshot)
        thin_history(self.grids, GRIDS_KEPT)

    def add_pose(self, uav: str, position: Any) -> None:
        trajectory = self.trajectories.get(uav)
        if trajectory is None:
            trajectory = self.trajectories[uav] = Trajectory()
        trajectory.append(position)

    def settle(self, final_alarms: list[dict[str, Any]]) -> None:
        """End each alarm's history on its final state (``summary["alarms"]``), so that the
        map and the tables say the same: the last record seen may be older than the end."""
        for a in final_alarms:
            samples = self.alarms.get(a["id"])
            std = np.asarray(a.get("std") or [np.nan] * 3, dtype=float)
            position = a.get("position")
            if not samples:
                if position is None or not np.all(np.isfinite(std)):
                    continue
                t, cov = float("nan"), np.diag(std**2)
            else:
                last = samples[-1]
                if last.status == a["status"] and last.p == a["p"]:
                    continue
                t, cov = last.t, last.cov
                position = last.position if position is None else position
            self.add_alarm(
                a["id"], AlarmSample(t, np.asarray(position, float), cov, a["p"], a["status"])
            )
