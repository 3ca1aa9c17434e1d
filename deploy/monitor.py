"""The mission monitor: a passive blackboard node that follows a run and writes its results.

It only reads the blackboard (so it works the same for the embedded mission and for
``comets launch``, where every other node is another process): alarms, events, the grid, poses,
tasks, progress of the lockstep, stabilized frames and Karma's overview images. From them it
tells the stage and mission time, decides when the mission is over, and writes
``summary.json``, ``alarms.geojson``, the figures, videos and ``report.html``.
"""

from __future__ import annotations

import json
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import av
import cv2
import numpy as np

from blackboard.board import Board
from comets_core import keys
from comets_core.lockstep import PROGRESS_PREFIX
from comets_core.messages import Alarm, Event, Frame, Grid, MessageError, Pose, Task
from deploy.delivery import delivery
from deploy.geojson import alarms_feature_collection, enu_to_wgs84, utm_epsg
from deploy.history import AlarmSample, GridSnapshot, MissionHistory, Terrain, thin_history
from deploy.mission_summary import image_channel_summary, to_mm, to_ms
from deploy.report import write_report
from deploy.video import H264Writer
from uav_sim.scenario import Scenario

log = logging.getLogger(__name__)
#: Karma's overview images kept for the mosaic: every other one from the observation on, as
#: JPEG (decoded only for the mosaic: a decoded image is ~10 times its JPEG)
OVERVIEW_KEPT = 12
#: Heliv IR frames kept for Figure 16 (it draws 6), thinned to span the whole mission
SAMPLE_FRAMES_KEPT = 48

CHANNELS = ("control", "telemetry", "bulk")

#: summary.json's format name and version (2: units, frame, rounding, lat/lon/utm per alarm).
SUMMARY_FORMAT = "comets-ps/summary"
SUMMARY_VERSION = 2
SUMMARY_UNITS = {
    "position": "m (local ENU: east, north, up)",
    "std": "m",
    "cov": "m²",
    "utm": "m (easting, northing)",
    "lat": "degrees (WGS84)",
    "lon": "degrees (WGS84)",
    "error_m": "m (horizontal)",
    "t": "s (simulated mission time)",
    "sim_time_s": "s (simulated)",
    "wall_time_s": "s (wall clock)",
    "bytes": "bytes on the wire",
}


@dataclass
class MissionMonitor:
    """Follows one mission through its blackboard node ``bb`` (module docstring)."""

    scenario: Scenario
    sim_nodes: list[str]
    history: MissionHistory = field(default_factory=MissionHistory)
    alarms: dict[int, Alarm] = field(default_factory=dict)
    events: list[Event] = field(default_factory=list)
    tasks: dict[str, Task] = field(default_factory=dict)
    progress: dict[str, float] = field(default_factory=dict)
    #: where the stabilized videos are encoded as frames arrive (``None``: no videos); one
    #: frame at a time, so that a long mission's frames never pile up in memory
    video_dir: Path | None = None
    videos: dict[str, H264Writer] = field(default_factory=dict)
    overview: list[bytes] = field(default_factory=list)  # JPEG
    _overview_seen: int = 0
    overview_where: list[tuple[float, float, float, float] | None] = field(default_factory=list)
    sample_frames: list[dict[str, Any]] = field(default_factory=list)
    observing_since: float | None = None
    #: alarm id -> mission time of its first observe task (the observation round's fires)
    #: (None: an observe task without an alarm)
    observe_starts: dict[int | None, float] = field(default_factory=dict)
    rejected: int = 0
    _searched: bool = False  # a search task was seen (all-idle after it: the patrol is done)
    lock: threading.Lock = field(default_factory=threading.Lock)
    _video_lock: threading.Lock = field(default_factory=threading.Lock)

    def attach(self, bb: Board) -> MissionMonitor:
        bb.watch("dacle/alarms/*", self._on_alarm)
        bb.watch(keys.DACLE_EVENTS, self._on_event)
        bb.watch(keys.DACLE_GRID, self._on_grid)
        bb.watch("uav/*/pose", self._on_pose)
        bb.watch("uav/*/task", self._on_task)
        bb.watch(f"{PROGRESS_PREFIX}/*", self._on_progress)
        bb.watch("aiip/*/*/stabilized", self._on_stabilized)
        bb.watch(keys.uav_frame("karma", "left"), self._on_overview)
        bb.watch(keys.uav_frame("heliv", "ir"), self._on_sample_frame)
        return self

    # ------------------------------------------------------------------ watchers

    def _decode(self, cls: Any, rec: Any) -> Any:
        try:
            return cls.from_dict(rec.value)
        except MessageError:
            self.rejected += 1
            return None

    def _on_alarm(self, rec: Any) -> None:
        a = self._decode(Alarm, rec)
        if a is not None:
            with self.lock:
                self.alarms[a.id] = a
                self.history.add_alarm(a.id, AlarmSample(a.t, a.position, a.cov, a.p, a.status))

    def _on_event(self, rec: Any) -> None:
        e = self._decode(Event, rec)
        if e is not None:
            with self.lock:
                self.events.append(e)

    def _on_grid(self, rec: Any) -> None:
        g = self._decode(Grid, rec)
        if g is not None:
            snap = GridSnapshot(g.t, g.probabilities, tuple(g.origin), g.resolution)
            with self.lock:
                self.history.add_grid(snap)

    def _on_pose(self, rec: Any) -> None:
        p = self._decode(Pose, rec)
        if p is not None:
            with self.lock:
                self.history.add_pose(p.uav, p.position)

    def _on_task(self, rec: Any) -> None:
        task = self._decode(Task, rec)
        if task is not None:
            with self.lock:
                self.tasks[task.uav] = task
                if task.kind == "observe":
                    self.observe_starts.setdefault(task.alarm, task.t)
                self._searched |= task.kind == "search"

    def _on_progress(self, rec: Any) -> None:
        node = rec.key.rsplit("/", 1)[-1]
        t = rec.value.get("t") if isinstance(rec.value, dict) else None
        if isinstance(t, (int, float)):
            with self.lock:
                self.progress[node] = float(t)

    def _on_stabilized(self, rec: Any) -> None:
        if self.video_dir is None:
            return
        v = rec.value
        img = cv2.imdecode(np.frombuffer(v.get("jpeg", b""), np.uint8), cv2.IMREAD_COLOR)
        if img is not None:
            name = f"{v['uav']}_{v['cam']}"
            with self._video_lock:  # this watch's thread encodes; the end closes the files
                video = self.videos.get(name)
                if video is None:
                    video = self.videos[name] = H264Writer(
                        self.video_dir / f"stabilized_{name}.mp4", fps=2.0
                    )
                try:
                    video.add(img)
                except (ValueError, av.error.FFmpegError) as exc:
                    log.warning("stabilized video %s: frame left out (%s)", name, exc)

    def _on_overview(self, rec: Any) -> None:
        if self.observing_since is None:
            return
        jpeg = rec.value.get("jpeg", b"")
        img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
        if img is not None:
            self._overview_seen += 1
            if self._overview_seen % 2 == 0 or len(self.overview) >= OVERVIEW_KEPT:
                return  # the mosaic takes every other image, and this many
            try:  # camera position and focal length, for the mosaic's ground scale
                f = Frame.from_dict(rec.value)
                where = (*(float(x) for x in f.pose.position), float(f.camera.K[0, 0]))
            except (MessageError, AttributeError, IndexError):
                where = None
            with self.lock:
                self.overview.append(jpeg)
                self.overview_where.append(where)

    def _on_sample_frame(self, rec: Any) -> None:
        with self.lock:
            self.sample_frames.append(rec.value)
            thin_history(self.sample_frames, SAMPLE_FRAMES_KEPT)

    # ------------------------------------------------------------------ state

    def sim_time(self) -> float:
        """Mission time every simulator node has reached (0 before the first step)."""
        with self.lock:
            times = [self.progress.get(n) for n in self.sim_nodes]
        return 0.0 if None in times or not times else float(min(times))

    def settle(self, nodes: list[str], until: float, timeout: float = 10.0) -> bool:
        """After the simulator stopped at mission time ``until``: wait until ``nodes`` have
        completed that last step, so the final alarms hold every measure sensed (and equal an
        offline replay)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if all(self.progress.get(n, -math.inf) >= until - 1e-9 for n in nodes):
                    return True
            time.sleep(0.02)
        return False

    def stage(self) -> str:
        with self.lock:
            kinds = {t.kind for t in self.tasks.values()}
        if "observe" in kinds:
            return "observation"
        if "goto_view" in kinds:
            return "confirmation"
        if kinds == {"idle"}:
            return "done" if self._searched else "idle"
        return "search" if kinds else "idle"

    def supervise(
        self,
        *,
        observe_time: float,
        max_sim_time: float,
        stop_at: Callable[[float], None] | None = None,
        say: Callable[[str], None] | None = print,
        alive: Callable[[], bool] = lambda: True,
        print_every: float = 30.0,
    ) -> str:
        """Wait until the mission is over; returns why (a progress line every ``print_every``).

        The end is a mission time fixed by the mission itself, not by when this loop looks:
        ``max_sim_time``, or ``observe_time`` after the sensing time of the first ``observe``
        task of the last fire observed (the control centre orbits each confirmed fire in turn,
        ``uav_sim.observation``, and sends the observers on before that time). ``stop_at(t)``
        tells the simulator(s) to stop stepping at ``t`` (called with the time limit first,
        then with each new end of the observation), so runs of the same seed end on the same
        step.
        """
        last_print = -math.inf
        end = float(max_sim_time)
        if stop_at is not None:
            stop_at(end)
        while True:
            time.sleep(0.05)
            t = self.sim_time()
            stage = self.stage()
            with self.lock:
                starts = list(self.observe_starts.values())
            if starts:
                self.observing_since = min(starts)
                observed_end = min(float(max_sim_time), max(starts) + observe_time)
                if observed_end != end:
                    end = observed_end
                    if stop_at is not None:
                        stop_at(end)
            if say is not None and t - last_print >= print_every:
                last_print = t
                with self.lock:
                    alarms = " ".join(
                        f"#{a.id}:{a.status[:4]} p={a.p:.2f}" for a in self.alarms.values()
                    )
                say(f"t={t:6.0f} s  stage={stage:<12} alarms: {alarms or '-'}")
            if t >= end - 1e-9:
                return "observation done" if self.observing_since is not None else "time limit"
            if stage == "done":  # the control centre's patrol is over, nothing pending
                if stop_at is not None:
                    stop_at(t)
                return "patrol done"
            if not alive():
                return "a node stopped"

    # ------------------------------------------------------------------ results

    def summary(
        self,
        true_fires: np.ndarray,
        seed: int,
        wall_time: float,
        stats: dict[str, dict[str, Any]],
        bytes_by_channel: list[int] | None,
    ) -> dict[str, Any]:
        """``summary.json`` (layout in docs/mission.md, format :data:`SUMMARY_FORMAT`).

        Positions are local ENU metres (mm resolution), with their UTM and WGS84 equivalents
        per alarm; times are simulated seconds (ms resolution).
        """
        fires = np.asarray(true_fires, dtype=float).reshape(-1, 3)
        area = self.scenario.area
        origin = (area.origin_e, area.origin_n)
        alarms = []
        ordered = sorted(self.alarms.values(), key=lambda a: a.id)
        lonlat = (
            enu_to_wgs84(
                np.array([a.position for a in ordered]), origin, area.utm_zone, north=area.utm_north
            )
            if ordered
            else np.zeros((0, 2))
        )
        for a, (lon, lat) in zip(ordered, lonlat, strict=True):
            err = None
            if len(fires):
                err = to_mm(np.min(np.hypot(*(fires[:, :2] - a.position[:2]).T)))
            alarms.append(
                {
                    "id": a.id,
                    "status": a.status,
                    "p": round(float(a.p), 6),
                    "position": [to_mm(x) for x in a.position],
                    "std": [to_mm(s) for s in np.sqrt(np.diag(a.cov))],
                    "cov": [[round(float(x), 6) for x in row] for row in a.cov],
                    "utm": [to_mm(a.position[0] + origin[0]), to_mm(a.position[1] + origin[1])],
                    "lat": round(float(lat), 8),
                    "lon": round(float(lon), 8),
                    "error_m": err,
                    "sources": list(a.sources),
                    "merged_into": a.merged_into,
                }
            )
        messages = {
            ch: {
                "sent": sum(s["sent"][ch] for s in stats.values()),
                "received": sum(s["received"][ch] for n, s in stats.items() if n != "monitor"),
                "bytes": 0 if bytes_by_channel is None else int(bytes_by_channel[i]),
            }
            for i, ch in enumerate(CHANNELS)
        }
        for ch, acct in delivery(stats).items():  # expected / lost per class and consumer
            messages[ch].update(acct)
        frames = {  # per AIIP: processed, failed, dropped by reason (aiip.pose_quality)
            name: s["node"]
            for name, s in sorted(stats.items())
            if name.startswith("aiip") and isinstance(s.get("node"), dict)
        }
        return {
            "format": SUMMARY_FORMAT,
            "format_version": SUMMARY_VERSION,
            "units": SUMMARY_UNITS,
            "frame": {
                "kind": "local ENU (east, north, up), metres",
                "origin_utm": [float(origin[0]), float(origin[1])],
                "utm_zone": int(area.utm_zone),
                "hemisphere": "N" if area.utm_north else "S",
                "epsg": utm_epsg(area.utm_zone, north=area.utm_north),
                "height": "above the scenario DEM's vertical datum",
            },
            "scenario": self.scenario.name,
            "seed": int(seed),
            "true_fires": [[to_mm(x) for x in f] for f in fires],
            "alarms": alarms,
            "events": [{"t": to_ms(e.t), "type": e.type, "alarm": e.alarm} for e in self.events],
            "sim_time_s": to_ms(self.sim_time()),
            "wall_time_s": round(float(wall_time), 2),
            "frames": frames,
            "image_channel": image_channel_summary(stats),
            "messages": messages,
            "rejected": {n: s.get("rejected_total", 0) for n, s in stats.items()},
        }

    def write_outputs(
        self, out: Path, summary: dict[str, Any], *, report: bool = True, dem: Any = None
    ) -> None:
        out = Path(out)
        (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        area = self.scenario.area
        fc = alarms_feature_collection(
            summary["alarms"], (area.origin_e, area.origin_n), area.utm_zone, north=area.utm_north
        )
        (out / "alarms.geojson").write_text(json.dumps(fc, indent=2) + "\n")
        videos = self._write_videos()  # finished in any case: they were written as it ran
        if not report:
            return
        self.history.true_fires = [np.asarray(f) for f in summary["true_fires"]]
        self.history.frames = self._figure_frames()
        self.history.mosaic, self.history.mosaic_gsd = self._mosaic(dem)
        self.history.area = (area.e_min, area.e_max, area.n_min, area.n_max)
        if dem is not None:
            self.history.terrain = Terrain(
                np.asarray(dem.heights), tuple(dem.origin), float(dem.resolution)
            )
        write_report(out, summary, self.history, videos)

    def _write_videos(self) -> list[str]:
        """Finish the stabilized videos (encoded as their frames came, into ``video_dir``)."""
        names = []
        with self._video_lock:
            for _, video in sorted(self.videos.items()):
                path = video.close()
                if path is not None:
                    names.append(path.name)
            self.videos.clear()
        return names

    def _mosaic(self, dem: Any = None) -> tuple[np.ndarray | None, float | None]:
        """Karma's overview mosaic and its ground scale (m/px at the reference image)."""
        from aiip.mosaic import build_mosaic

        decoded = (
            cv2.imdecode(np.frombuffer(j, np.uint8), cv2.IMREAD_COLOR) for j in self.overview
        )
        images = [cv2.cvtColor(img, cv2.COLOR_BGR2RGB) for img in decoded if img is not None]
        if len(images) < 2:
            return None, None
        try:
            mosaic = build_mosaic(images).image  # in the pixels of the middle image
        except ValueError as exc:  # overview images that do not overlap: say so, go on
            log.warning("overview mosaic failed: %s", exc)
            return None, None
        where = self.overview_where[len(images) // 2]
        gsd = None
        if where is not None and dem is not None:
            e, n, u, fx = where
            ground = float(dem.height(e, n))
            if np.isfinite(ground) and u > ground and fx > 0:
                gsd = (u - ground) / fx  # a down-looking camera: metres per pixel
        return mosaic, gsd

    def _figure_frames(self) -> list[tuple[str, np.ndarray]]:
        """Figure 16: Heliv IR frames, segmented (red), with the final alarms projected."""
        from aiip.detector import FireDetector
        from comets_core import frames as fr

        if not self.sample_frames:
            return []
        detector = FireDetector.load("ir")
        picked: list[tuple[str, np.ndarray]] = []
        final = list(self.alarms.values())
        step = max(1, len(self.sample_frames) // 6)
        for value in self.sample_frames[::step][:6]:
            f = Frame.from_dict(value)
            grey = cv2.imdecode(np.frombuffer(f.jpeg, np.uint8), cv2.IMREAD_GRAYSCALE)
            if grey is None:
                continue
            mask = detector.mask(grey)
            rgb = np.stack([grey] * 3, axis=-1)
            rgb[mask] = (255, 40, 40)
            R, C = fr.camera_pose(
                f.pose.position, f.pose.attitude, f.pose.pan, f.pose.tilt, f.camera
            )
            for a in final:
                uv, front = fr.project(a.position[None], R, C, f.camera.K, f.camera.dist)
                if front[0] and np.all(np.isfinite(uv[0])):
                    u, v = (int(round(x)) for x in uv[0])
                    cv2.drawMarker(rgb, (u, v), (0, 255, 0), cv2.MARKER_CROSS, 12, 1)
            picked.append((f"heliv/ir t={f.t:.0f} s", rgb))
        return picked
