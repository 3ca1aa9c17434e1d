"""The alarm tracker: prediction, association, fusion, probabilities, births, merges (§4.2).

Composes the one-verb modules: :mod:`dacle.hypothesiser` (eq. 8 gate),
:mod:`dacle.associator` (nearest per UAV), :mod:`dacle.fusion` (eqs. 9-10),
:mod:`dacle.probability` (eqs. 3, 11, 12) and :mod:`dacle.visibility` (eq. 12's "in view").
Alarms are static (§4.2.1: the prediction is the identity), so frames can be fused in any order.

What the equations hide, and the choices made here (docs/dacle.md has the reasoning):

* **Duplicate tracks.** The gate ``d² ≤ 9`` rejects ~2.9 % of correct associations in 3-D, so a
  fire seen in many frames spawns duplicates. After every frame, tracks whose mutual distance
  passes the (configurable) merge gate are fused: information adds, looks are united.
* **P_D = 1.** Every ``P_D``/``P_F`` is clamped into ``[eps, 1 - eps]``, and an alarm is confirmed
  only with ``p > confirm`` *and* at least ``min_witnesses`` independent witnesses (positive looks,
  plus the fire-sensor grid), so eq. 3's ``p0 = 0.918`` from one infrared frame confirms nothing.
* **Correlated frames.** Eq. 11 assumes independent measures; consecutive frames of one camera
  are not. A camera's frames on one alarm are grouped into *looks*: a new look starts only when
  the viewing direction (alarm → camera) has turned by ``look_min_angle`` from every earlier look
  of that camera (or, optionally, after ``look_window`` seconds). A look contributes the *mean*
  log-likelihood ratio of its frames (eq. 11 for a detection, eq. 12 for a miss), so thirty
  frames of one sun-heated roof from one viewpoint are one witness. With ``look_min_angle=0`` every
  frame is its own look and the tracker is exactly the paper's eqs. 11-12.
* **Grid alarms.** A fire-sensor alarm is a *re-estimate* of the same region each time the grid
  changes, not a new independent measure: the track holds the latest grid ``[x, C, p]`` as a
  component that is replaced, never re-fused; camera information is kept apart and added to it.
* Positions follow the same looks: a look adds its measures' information-weighted mean with
  one measure's information (eqs. 9-10 per look), since frames of one viewpoint share their
  geolocation error; with ``look_min_angle=0`` this is eqs. 9-10 over every frame.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, Strict
from pydantic.dataclasses import dataclass as pydantic_dataclass

from comets_core.config import (
    STRICT,
    Flag,
    Integer,
    NonNegativeReal,
    PositiveReal,
    Real,
)
from comets_core.dem import DEM
from comets_core.messages import Alarm, Event, View
from dacle import probability as prob
from dacle.associator import associate_nearest
from dacle.detectability import Detectability, equivalent_radius, geometric_pd, look_geometry
from dacle.fusion import inv3
from dacle.grid import GridAlarm
from dacle.hypothesiser import PAPER_GATE, gate, mahalanobis2
from dacle.track import GridComponent, Look, Track
from dacle.visibility import alarms_in_view, terrain_clear


@pydantic_dataclass(frozen=True, config=STRICT)
class TrackerConfig:
    """Tracker parameters (defaults: the paper's, plus the documented fixes).

    A configuration file gives ``look_min_angle`` in degrees, as ``look_min_angle_deg``.
    """

    gate: PositiveReal = Field(PAPER_GATE, description="eq. 8 gate on d² (squared Mahalanobis)")
    merge_gate: NonNegativeReal = Field(
        16.27, description="d² between two tracks below which they are one fire (χ²₃ 99.9 %)"
    )
    confirm: Real = Field(0.9, description="p above which an alarm is confirmed")
    discard: Real = Field(0.2, description="p below which an alarm is discarded")
    min_witnesses: Integer = Field(
        2, description="independent positive looks (or the grid) needed to confirm"
    )
    eps: Real = Field(prob.EPS, description="P_D and P_F are kept in [eps, 1 - eps]")
    look_min_angle: NonNegativeReal = Field(
        math.radians(10.0), description="rad the view must turn for a new independent look"
    )
    look_window: Annotated[float, Strict(), Field(gt=0)] = Field(
        math.inf, description="s after which a new look starts even from the same viewpoint"
    )
    look_min_interval: NonNegativeReal = Field(
        0.0, description="s a camera's new look needs after its previous one (0: viewpoint only)"
    )
    confirm_max_std: PositiveReal = Field(
        2.0, description="m: largest horizontal σ of an alarm that may be confirmed"
    )
    relocate_distance: PositiveReal = Field(
        5.0, description="m an alarm moves before a 'relocated' event"
    )
    shared_error: Real = Field(
        0.3, description="fraction of a measure's covariance common to all looks of a UAV"
    )
    margin_px: NonNegativeReal = Field(0.0, description="px: visibility margin at the border")
    clearance: NonNegativeReal = Field(
        0.5, description="m of terrain clearance the line of sight needs (visibility)"
    )
    end_margin: NonNegativeReal = Field(
        3.0, description="m around the alarm where terrain does not block the view"
    )
    geometric_pd: Flag = Field(
        True, description="eq. 12 with P_D from the look's geometry (dacle.detectability)"
    )
    detectability: Detectability = Field(
        default_factory=Detectability, description="[tracker.detectability]: P_D^geo parameters"
    )
    witness_unit: Literal["viewpoint", "vehicle", "look"] = Field(
        "vehicle", description="what counts as one confirmation witness (docs/dacle.md)"
    )
    witness_all_cameras: Flag = Field(
        True,
        description="a camera's look witnesses only when its vehicle's other cameras looked "
        "from there without a confident miss",
    )
    witness_veto: PositiveReal = Field(
        1.0, description="a miss of another camera with a vote below -witness_veto vetoes a look"
    )
    camera_stale: PositiveReal = Field(
        60.0, description="s after its last frame that a camera still counts among its vehicle's"
    )

    @classmethod
    def paper(cls) -> TrackerConfig:
        """The paper's equations literally (eqs. 3-12): every frame an independent measure
        (no looks, no shared navigation error), eq. 12 with the camera's constant ``P_D`` over
        the binary "in view" test, no merging of duplicates, confirmation on ``p`` alone, and
        ``P_D``/``P_F`` clamped only by a negligible ``eps`` (so Table I's ``P_D = 1`` is
        absorbing, as eq. 12 makes it). docs/dacle.md, "The paper's equations, one switch away".
        """
        return cls(
            merge_gate=0.0,
            min_witnesses=1,
            confirm_max_std=1e9,
            look_min_interval=0.0,
            eps=1e-9,
            look_min_angle=0.0,
            shared_error=0.0,
            geometric_pd=False,
            witness_unit="look",
            witness_all_cameras=False,
        )

    def __post_init__(self) -> None:
        if not 0.0 < self.discard < self.confirm < 1.0:
            raise ValueError(f"need 0 < discard < confirm < 1, got {self.discard}, {self.confirm}")
        if self.gate <= 0 or self.merge_gate < 0:
            raise ValueError("gates must be positive")
        if not 0.0 < self.eps < 0.5:
            raise ValueError(f"eps={self.eps} outside (0, 0.5)")
        if self.min_witnesses < 1:
            raise ValueError("min_witnesses must be >= 1")
        if not 0.0 <= self.shared_error < 1.0:
            raise ValueError(f"shared_error={self.shared_error} outside [0, 1)")


def _unit(v: np.ndarray) -> np.ndarray | None:
    n = float(np.linalg.norm(v))
    return v / n if n > 0 else None


class AlarmTracker:
    """Static-alarm tracker of paper §4.2 (pure: no I/O; the node feeds it frames in time order).

    Parameters
    ----------
    config
        :class:`TrackerConfig`.
    dem
        Terrain for the line-of-sight test of eq. 12 (None: no occlusion test).
    """

    def __init__(self, config: TrackerConfig | None = None, dem: DEM | None = None) -> None:
        self.config = config or TrackerConfig()
        self.dem = dem
        self.tracks: dict[int, Track] = {}
        self._grid_tracks: dict[int, int] = {}  # grid alarm id -> track id
        self._next_id = 1
        self.changed: set[int] = set()  # tracks changed since the caller last cleared it
        self.hidden: set[int] = set()  # duplicates merged in the frame that created them
        self.counts = {"suppressed": 0, "merged": 0, "births": 0}
        # track id -> (measures, Σ ln r): the radius its measures' blobs imply (geometric mean)
        self._extent: dict[int, tuple[int, float]] = {}
        # vehicle -> camera -> time of its last processed frame (the vehicle's cameras)
        self._cameras: dict[str, dict[str, float]] = {}

    # ------------------------------------------------------------------ helpers

    def fleet(self) -> set[str]:
        """The vehicles heard from: those whose cameras processed frames, and the fire-sensor
        grid's (its components' sources)."""
        grids = {tr.grid.source.split("/", 1)[0] for tr in self.tracks.values() if tr.grid}
        return set(self._cameras) | grids

    def cameras(self, t: float) -> dict[str, set[str]]:
        """Each vehicle's cameras that processed a frame in the last ``camera_stale`` s."""
        stale = t - self.config.camera_stale
        return {
            uav: {cam for cam, last in cams.items() if last >= stale}
            for uav, cams in self._cameras.items()
        }

    def active_tracks(self) -> list[Track]:
        return [t for t in self.tracks.values() if t.active]

    def _new_track(self, t: float) -> Track:
        track = Track(
            id=self._next_id,
            t=t,
            shared_error=self.config.shared_error,
            witness_unit=self.config.witness_unit,
            witness_angle=self.config.look_min_angle,
        )
        self._next_id += 1
        self.tracks[track.id] = track
        self.counts["births"] += 1
        return track

    def _clamp(self, v: float) -> float:
        return min(max(float(v), self.config.eps), 1.0 - self.config.eps)

    def _vote(
        self, track: Track, source: str, direction: np.ndarray | None, t: float, llr: float
    ) -> Look:
        """Add one frame's vote to the look it belongs to (see the module docstring)."""
        cfg = self.config
        looks = track.looks.setdefault(source, [])
        target: Look | None = None
        if cfg.look_min_angle > 0:
            best = math.inf
            for look in looks:
                if t - look.t0 >= cfg.look_window:
                    continue
                if direction is None or look.direction is None:
                    angle = 0.0 if look is looks[-1] else math.inf
                else:
                    angle = math.acos(min(1.0, max(-1.0, float(direction @ look.direction))))
                if angle < cfg.look_min_angle and angle < best:
                    best, target = angle, look
        if target is None and looks and 0 <= t - looks[-1].t0 < cfg.look_min_interval:
            # a camera's navigation error decorrelates over time, not over viewpoint: a
            # viewpoint reached within the interval joins the camera's latest look
            target = looks[-1]
        if target is None:
            target = Look(direction=direction, t0=t)
            looks.append(target)
        target.n += 1
        target.llr_sum += llr
        return target

    @staticmethod
    def _fuse_into(look: Look, x: np.ndarray, C: np.ndarray) -> None:
        """Add one measure's information to its look (eqs. 9-10 in information form)."""
        Ym = inv3(C)
        look.Y = look.Y + Ym
        look.y = look.y + Ym @ x
        look.m += 1

    def _blob_radii(
        self, view: View | None, x_m: np.ndarray, area_px: np.ndarray | None
    ) -> np.ndarray | None:
        """The fire radius (m) each measure's blob implies, seen from ``view``."""
        if view is None or area_px is None or len(x_m) == 0:
            return None
        area = np.asarray(area_px, dtype=np.float64).reshape(-1)
        if len(area) != len(x_m):
            raise ValueError(f"{len(area)} blob areas for {len(x_m)} measures")
        d, elevation = look_geometry(view, x_m)
        focal = float(view.camera.K[0, 0])
        return equivalent_radius(focal, d, elevation, area, self.config.detectability)

    def _add_extent(self, tid: int, radii: np.ndarray | None, j: int) -> None:
        if radii is None or not (radii[j] > 0 and math.isfinite(radii[j])):
            return
        n, s = self._extent.get(tid, (0, 0.0))
        self._extent[tid] = (n + 1, s + math.log(float(radii[j])))

    def measured_radius(self, tid: int) -> float:
        """The radius (m) the track's measures found (geometric mean), NaN before any."""
        n, s = self._extent.get(tid, (0, 0.0))
        return math.exp(s / n) if n else math.nan

    # ------------------------------------------------------------------ camera frames

    def process_frame(
        self,
        t: float,
        uav: str,
        cam: str,
        pd: float,
        pf: float,
        x_m: np.ndarray,
        C_m: np.ndarray,
        view: View | None = None,
        area_px: np.ndarray | None = None,
    ) -> tuple[list[Event], set[int]]:
        """Fuse the measures of one processed frame (eqs. 8-12, births, merges).

        Parameters
        ----------
        t
            Sensing time of the frame.
        uav, cam
            Its camera (the source of eq. 12 and of the look grouping).
        pd, pf
            Characterization of the frame's segmentation (Table I), clamped into the margin.
        x_m, C_m
            ``(N, 3)`` and ``(N, 3, 3)`` geolocated measures (N may be 0).
        view
            What the frame could see; None skips negative information (eq. 12).
        area_px
            ``(N,)`` blob areas of the measures: with ``view``, the radius each blob implies
            becomes the alarm's measured extent, which eq. 12's ``P_D^{geo}`` expects a later
            look to see (:mod:`dacle.detectability`).

        Returns
        -------
        events, associated
            Replanning events, and the ids of the tracks a measure of this frame went to (a View
            arriving late applies eq. 12 to the others with :meth:`apply_view`).
        """
        cfg = self.config
        pd, pf = self._clamp(pd), self._clamp(pf)
        source = f"{uav}/{cam}"
        cams = self._cameras.setdefault(uav, {})
        cams[cam] = max(cams.get(cam, -math.inf), t)
        x_m = np.asarray(x_m, dtype=np.float64).reshape(-1, 3)
        C_m = np.asarray(C_m, dtype=np.float64).reshape(-1, 3, 3)
        active = self.active_tracks()
        touched: set[int] = set()
        associated: set[int] = set()
        new_ids: list[int] = []
        pos_llr = float(prob.detected_llr(pd, pf))
        cam_pos = None if view is None else np.asarray(view.position, dtype=np.float64)
        radii = self._blob_radii(view, x_m, area_px)
        if active:
            xa = np.array([tr.position for tr in active])
            Ca = np.array([tr.cov for tr in active])
        else:
            xa, Ca = np.zeros((0, 3)), np.zeros((0, 3, 3))
        ai, mj, d2 = gate(xa, Ca, x_m, C_m, cfg.gate)
        asc = associate_nearest(ai, mj, d2, np.zeros(len(x_m), dtype=np.int64), len(x_m))
        self.counts["suppressed"] += int(asc.suppressed.sum())
        for j in np.flatnonzero(asc.alarm >= 0):
            track = active[int(asc.alarm[j])]
            track.n_measures += 1
            track.sources.add(source)
            d = None if cam_pos is None else _unit(cam_pos - track.position)
            self._fuse_into(self._vote(track, source, d, t, pos_llr), x_m[j], C_m[j])
            self._add_extent(track.id, radii, j)
            track.t = max(track.t, t)
            touched.add(track.id)
            associated.add(track.id)
        for j in np.flatnonzero(asc.unassociated):
            track = self._new_track(t)
            track.n_measures = 1
            track.sources.add(source)
            d = None if cam_pos is None else _unit(cam_pos - x_m[j])
            self._fuse_into(self._vote(track, source, d, t, pos_llr), x_m[j], C_m[j])
            self._add_extent(track.id, radii, j)
            touched.add(track.id)
            new_ids.append(track.id)
            associated.add(track.id)
        if view is not None:
            touched |= self._negative(view, t, [tr for tr in active if tr.id not in associated])
        for tid in touched:
            self.tracks[tid].refresh()
        events, merged_ids = self._births_and_merges(t, touched, new_ids)
        self.changed |= (touched | merged_ids) - self.hidden
        return events, associated

    def _births_and_merges(
        self, t: float, touched: set[int], new_ids: list[int]
    ) -> tuple[list[Event], set[int]]:
        """Merge duplicates, then the events: a track born and merged at once is never seen."""
        merged_ids, merge_events = self._merge(touched, t)
        born = set(new_ids)
        events: list[Event] = []
        for tid in new_ids:
            track = self.tracks[tid]
            if track.merged_into is None:
                track.reported = track.position.copy()
                events.append(Event(t, "detected", tid, track.position.copy(), self._p(track)))
            else:
                self.hidden.add(tid)  # born and merged at once: never announced
        events += [e for e in merge_events if e.alarm not in born]
        events += self._statuses((touched | merged_ids) & set(self.tracks), t)
        return events, merged_ids

    def apply_view(self, view: View, associated: set[int]) -> list[Event]:
        """Eq. 12 for a View that arrived after its frame's measures were fused."""
        others = [tr for tr in self.active_tracks() if tr.id not in associated]
        touched = self._negative(view, view.t, others)
        for tid in touched:
            self.tracks[tid].refresh()
        self.changed |= touched
        return self._statuses(touched, view.t)

    def _negative(self, view: View, t: float, candidates: list[Track]) -> set[int]:
        """Eq. 12 on the candidate tracks in the view of ``view`` (one miss vote each)."""
        if not candidates:
            return set()
        cfg = self.config
        pts = np.array([tr.position for tr in candidates])
        pd, pf = self._clamp(view.pd), self._clamp(view.pf)
        if cfg.geometric_pd:
            covs = np.array([tr.cov for tr in candidates])
            measured = np.array([self.measured_radius(tr.id) for tr in candidates])
            pd_look = geometric_pd(view, pts, covs, pd, pf, cfg.detectability, measured)
            seen = pd_look > pf
            if self.dem is not None and np.any(seen):
                idx = np.flatnonzero(seen)
                clear = terrain_clear(
                    self.dem,
                    view.position,
                    pts[idx],
                    clearance=cfg.clearance,
                    end_margin=cfg.end_margin,
                )
                seen[idx[~clear]] = False
            neg = prob.missed_llr(pd_look, pf)
        else:
            seen = alarms_in_view(
                view,
                pts,
                self.dem,
                margin_px=cfg.margin_px,
                clearance=cfg.clearance,
                end_margin=cfg.end_margin,
            )
            neg = np.full(len(pts), float(prob.missed_llr(pd, pf)))
        source = f"{view.uav}/{view.cam}"
        out = set()
        for k in np.flatnonzero(seen):
            track = candidates[int(k)]
            d = _unit(np.asarray(view.position) - track.position)
            self._vote(track, source, d, t, float(neg[k]))
            track.t = max(track.t, t)
            out.add(track.id)
        return out

    # ------------------------------------------------------------------ fire-sensor grid

    def update_grid(
        self,
        t: float,
        alarms: list[GridAlarm],
        stale_p: dict[int, float] | None = None,
        source: str = "firesensor",
    ) -> list[Event]:
        """Enter the grid's current alarms (§4.1.2) into the tracker.

        A grid alarm id is bound to one track for good. A new id binds to the nearest gated
        track (eq. 8) — active, or discarded while its own region is still present (so a region
        that splits or is relabelled raises no second alarm) — or starts a track. A track's grid
        component is its largest present region, *replaced* at every extraction. When none of
        a track's regions is present any more, the component keeps its place with the grid's
        current belief there (``stale_p[id]``), so negative fire-sensor readings still lower
        the track. Discarded tracks are updated silently (no event, no publication).
        """
        touched: set[int] = set()
        new_ids: list[int] = []
        by_track: dict[int, list[GridAlarm]] = {}
        for ga in alarms:
            tid = self._grid_tracks.get(ga.id)
            if tid is None:
                tid = self._bind_grid_alarm(t, ga, new_ids, source)
            by_track.setdefault(tid, []).append(ga)
        for tid, regions in by_track.items():
            track = self.tracks[tid]
            main = max(regions, key=lambda g: (g.n_cells, -g.id))
            track.grid = GridComponent(
                main.id, main.position.copy(), main.cov.copy(), self._clamp(main.p), source=source
            )
            track.sources.add(source)
            if track.active:
                track.t = max(track.t, t)
                touched.add(tid)
            else:
                track.refresh()
        for tid in set(self._grid_tracks.values()) - set(by_track):
            track = self.tracks[tid]
            if track.grid is None:
                continue
            if not track.active:
                track.grid.live = False  # its regions are gone: a new one there is news
                continue
            p = (stale_p or {}).get(track.grid.grid_id)
            if track.grid.live or (p is not None and p != track.grid.p):
                track.grid.live = False
                if p is not None:
                    track.grid.p = self._clamp(p)
                track.t = max(track.t, t)
                touched.add(tid)
        for tid in touched:
            self.tracks[tid].refresh()
        events, merged_ids = self._births_and_merges(t, touched, new_ids)
        self.changed |= (touched | merged_ids) - self.hidden
        return events

    def grid_components(self) -> dict[int, GridComponent]:
        """The grid component of the track each known grid alarm id is bound to."""
        out = {}
        for gid, tid in self._grid_tracks.items():
            comp = self.tracks[tid].grid
            if comp is not None:
                out[gid] = comp
        return out

    def _bind_grid_alarm(
        self, t: float, ga: GridAlarm, new_ids: list[int], source: str = "firesensor"
    ) -> int:
        """Track id a new grid alarm id belongs to (see :meth:`update_grid`)."""
        # a discarded track takes the region only while its own region is still there (a split
        # or a relabelling of the same hot cells); once the grid had cleared it, a region that
        # forms again is new fire-sensor evidence and a new alarm
        # Tracks born in this same call are other regions of the same extraction (the grid
        # already separates them); they also hold no estimate yet (placeholder 0, I).
        born = set(new_ids)
        cands = [
            tr
            for tr in self.tracks.values()
            if tr.merged_into is None
            and tr.id not in self.hidden
            and tr.id not in born
            and (tr.active or (tr.grid is not None and tr.grid.live))
        ]
        if cands:
            xa = np.array([tr.position for tr in cands])
            Ca = np.array([tr.cov for tr in cands])
            d2 = mahalanobis2(xa - ga.position, Ca + ga.cov)
            k = int(np.argmin(d2))
            if d2[k] <= self.config.gate:
                self._grid_tracks[ga.id] = cands[k].id
                return cands[k].id
        track = self._new_track(t)
        track.grid = GridComponent(
            ga.id, ga.position.copy(), ga.cov.copy(), self._clamp(ga.p), source=source
        )
        track.refresh()
        new_ids.append(track.id)
        self._grid_tracks[ga.id] = track.id
        return track.id

    # ------------------------------------------------------------------ merge and status

    @staticmethod
    def _p(track: Track) -> float:
        return min(max(track.p, 0.0), 1.0)

    def _merge(self, touched: set[int], t: float) -> tuple[set[int], list[Event]]:
        """Fuse tracks whose mutual distance passes the merge gate (one fire, one alarm)."""
        cfg = self.config
        changed: set[int] = set()
        events: list[Event] = []
        if cfg.merge_gate <= 0:
            return changed, events
        queue = [tid for tid in sorted(touched) if self.tracks[tid].active]
        while queue:
            tid = queue.pop(0)
            a = self.tracks[tid]
            if not a.active:
                continue
            others = [tr for tr in self.active_tracks() if tr.id != a.id]
            if a.grid is not None and a.grid.live:
                others = [tr for tr in others if tr.grid is None or not tr.grid.live]
            if not others:
                continue
            xb = np.array([tr.position for tr in others])
            Cb = np.array([tr.cov for tr in others])
            d2 = mahalanobis2(xb - a.position, Cb + a.cov)
            k = int(np.argmin(d2))
            if d2[k] > cfg.merge_gate:
                continue
            b = others[k]
            keep, gone = (a, b) if a.id < b.id else (b, a)
            self._absorb(keep, gone)
            gone.status = "merged"  # published with the id it went into; not a "no fire"
            gone.merged_into = keep.id
            gone.t = max(gone.t, t)
            keep.t = max(keep.t, t)
            keep.refresh()
            self.counts["merged"] += 1
            changed |= {keep.id, gone.id}
            events.append(Event(t, "merged", gone.id, keep.position.copy(), self._p(keep)))
            queue.append(keep.id)  # the merged track may now reach a third one
        return changed, events

    def _absorb(self, keep: Track, gone: Track) -> None:
        keep.n_measures += gone.n_measures
        if gone.id in self._extent:
            n, s = self._extent.get(keep.id, (0, 0.0))
            n2, s2 = self._extent[gone.id]
            self._extent[keep.id] = (n + n2, s + s2)
        keep.sources |= gone.sources
        if gone.grid is not None and (keep.grid is None or not keep.grid.live):
            keep.grid = gone.grid
        for gid, tid in self._grid_tracks.items():
            if tid == gone.id:
                self._grid_tracks[gid] = keep.id
        for source, looks in gone.looks.items():
            mine = keep.looks.setdefault(source, [])
            for look in looks:
                # The same viewpoint of the same camera is one look, whichever track held it.
                twin = None
                if self.config.look_min_angle > 0 and look.direction is not None:
                    for m in mine:
                        if (
                            m.direction is not None
                            and math.acos(min(1.0, max(-1.0, float(m.direction @ look.direction))))
                            < self.config.look_min_angle
                        ):
                            twin = m
                            break
                if twin is None:
                    mine.append(look)
                else:
                    twin.absorb(look)

    def _located(self, tr: Track) -> bool:
        """Whether the alarm's horizontal position is known well enough to be a confirmed fire:
        a confirmation says "a fire *here*", and one 10 m off is a false alarm where it points."""
        lam = float(np.linalg.eigvalsh(tr.cov[:2, :2])[-1])
        return lam <= self.config.confirm_max_std**2

    def _statuses(self, ids: set[int], t: float) -> list[Event]:
        """Confirm / discard (§4.2.3 thresholds + the witness rule) and relocation events."""
        cfg = self.config
        events: list[Event] = []
        cameras = self.cameras(t) if cfg.witness_all_cameras else None
        fleet = self.fleet()
        for tid in sorted(ids):
            tr = self.tracks[tid]
            if not tr.active:
                continue
            if tr.p < cfg.discard:
                tr.status = "discarded"
                events.append(Event(t, "discarded", tid, tr.position.copy(), self._p(tr)))
                continue
            if (
                tr.status == "tentative"
                and tr.p > cfg.confirm
                and tr.witnesses(cameras, fleet, cfg.witness_veto) >= cfg.min_witnesses
                and self._located(tr)
            ):
                tr.status = "confirmed"
                events.append(Event(t, "confirmed", tid, tr.position.copy(), self._p(tr)))
            if tr.reported is None:
                tr.reported = tr.position.copy()
            elif np.linalg.norm(tr.position - tr.reported) >= cfg.relocate_distance:
                tr.reported = tr.position.copy()
                events.append(Event(t, "relocated", tid, tr.position.copy(), self._p(tr)))
        return events

    def alarms(self) -> list[Alarm]:
        """Every announced track as an :class:`~comets_core.messages.Alarm` (discarded ones
        included; duplicates merged in the frame that created them were never announced)."""
        return [tr.to_alarm() for tr in self.tracks.values() if tr.id not in self.hidden]
