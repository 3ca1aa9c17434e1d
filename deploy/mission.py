"""``comets mission``: the paper's §5 experiment end to end on an embedded blackboard.

Every subsystem is a node of an in-process :class:`blackboard.Mesh` and talks to the others only
through the blackboard:

    vehicles (uav_sim)  ──poses, fire-sensor readings, JPEG frames──▶  AIIP per camera
    AIIP ──measures, views──▶ DACLE ──alarms, events, grid──▶ control centre ──tasks──▶ vehicles

The run is in lockstep (:mod:`comets_core.lockstep`): each simulated step is complete only when
every consumer has processed it, so the outcome depends on the seed alone, and the simulation
goes as fast as the consumers keep up (or at ``speed`` × real time). A passive monitor node
records every record to ``recording.mcap`` and collects what the report draws.
"""

from __future__ import annotations

import json
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from aiip.detector import FireDetector
from aiip.node import AiipNode
from aiip.pipeline import FrameProcessor
from blackboard import Mesh
from comets_core import keys
from comets_core.lockstep import StepBarrier
from comets_core.messages import Alarm, Event, Grid, MessageError, Pose
from dacle.core import DacleConfig
from dacle.node import DacleNode
from deploy.geojson import alarms_feature_collection
from deploy.recording import McapRecorder
from deploy.report import AlarmSample, GridSnapshot, MissionHistory, write_report
from uav_sim.control_centre import ControlCentre
from uav_sim.node import ControlCentreNode, SimulationNode
from uav_sim.scenario import Scenario, load_scenario
from uav_sim.world import World

log = logging.getLogger(__name__)

#: The cameras whose AIIP looks for fire (Karma's stereo bench only takes overview images).
FIRE_CAMERAS = (("heliv", "ir"), ("heliv", "visual"), ("marvin", "photo"))
CHANNELS = ("control", "telemetry", "bulk")


@dataclass
class MissionOptions:
    """What ``comets mission`` takes (times in simulated seconds)."""

    scenario: str = "lousa"
    seed: int | None = None
    out: Path | None = None
    speed: float | None = None  # None: as fast as the consumers keep up
    step: float = 1.0
    max_sim_time: float = 1800.0
    observe_time: float = 60.0
    record: bool = True
    report: bool = True
    progress: Callable[[str], None] | None = print


@dataclass
class _Monitor:
    """The passive observer: what the summary and the report need, from the blackboard."""

    history: MissionHistory = field(default_factory=MissionHistory)
    alarms: dict[int, Alarm] = field(default_factory=dict)
    events: list[Event] = field(default_factory=list)
    stabilized: dict[str, list[np.ndarray]] = field(default_factory=dict)
    overview: list[np.ndarray] = field(default_factory=list)
    sample_frames: list[tuple[str, Any]] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)
    observing_since: float | None = None
    rejected: int = 0

    def on_alarm(self, rec: Any) -> None:
        try:
            a = Alarm.from_dict(rec.value)
        except MessageError:
            self.rejected += 1
            return
        with self.lock:
            self.alarms[a.id] = a
            self.history.add_alarm(a.id, AlarmSample(a.t, a.position, a.cov, a.p, a.status))

    def on_event(self, rec: Any) -> None:
        try:
            e = Event.from_dict(rec.value)
        except MessageError:
            self.rejected += 1
            return
        with self.lock:
            self.events.append(e)

    def on_grid(self, rec: Any) -> None:
        try:
            g = Grid.from_dict(rec.value)
        except MessageError:
            self.rejected += 1
            return
        with self.lock:
            self.history.grids.append(
                GridSnapshot(g.t, g.probabilities, tuple(g.origin), g.resolution)
            )

    def on_pose(self, rec: Any) -> None:
        try:
            p = Pose.from_dict(rec.value)
        except MessageError:
            self.rejected += 1
            return
        with self.lock:
            self.history.add_pose(p.uav, p.position)

    def on_stabilized(self, rec: Any) -> None:
        v = rec.value
        img = cv2.imdecode(np.frombuffer(v.get("jpeg", b""), np.uint8), cv2.IMREAD_COLOR)
        if img is not None:
            with self.lock:
                self.stabilized.setdefault(f"{v['uav']}_{v['cam']}", []).append(img)

    def on_overview(self, rec: Any) -> None:
        if self.observing_since is None:
            return
        img = cv2.imdecode(np.frombuffer(rec.value.get("jpeg", b""), np.uint8), cv2.IMREAD_COLOR)
        if img is not None:
            with self.lock:
                self.overview.append(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))

    def on_heliv_frame(self, rec: Any) -> None:
        with self.lock:
            if len(self.sample_frames) < 400:
                self.sample_frames.append((rec.key, rec.value))


def dacle_config(scenario: Scenario) -> DacleConfig:
    """DACLE's configuration for a scenario: the grid covers the search area at 1 m²."""
    area = scenario.area
    shape = (int(round(area.size[1])), int(round(area.size[0])))
    return DacleConfig(grid_origin=(area.e_min, area.n_min), grid_shape=shape)


def default_out_dir(scenario: str, seed: int) -> Path:
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    return Path("runs") / f"{Path(scenario).stem}-{seed}-{stamp}"


class Mission:
    """One run of the mission (module docstring); :meth:`run` returns ``summary.json``'s dict."""

    def __init__(self, options: MissionOptions) -> None:
        self.opts = options
        self.scenario: Scenario = load_scenario(options.scenario)
        self.seed = self.scenario.seed if options.seed is None else int(options.seed)
        self.out = (
            Path(options.out) if options.out else default_out_dir(options.scenario, self.seed)
        )
        self.monitor = _Monitor()

    # ------------------------------------------------------------------ wiring

    def _say(self, text: str) -> None:
        if self.opts.progress is not None:
            self.opts.progress(text)

    def run(self) -> dict[str, Any]:
        self.out.mkdir(parents=True, exist_ok=True)
        wall0 = time.monotonic()
        world = World(self.scenario, seed=self.seed, idle_cameras=False)
        area = self.scenario.area
        mission = f"m{self.seed}x{int(time.time() * 1000) % 10**9}"
        mesh = Mesh(mission)
        stoppers: list[Callable[[], None]] = []
        recorder = None
        try:
            mon_bb = mesh.node("monitor")
            if self.opts.record:
                recorder = McapRecorder(
                    self.out / "recording.mcap",
                    metadata={
                        "scenario": self.scenario.name,
                        "scenario_path": str(Path(self.opts.scenario).resolve())
                        if Path(self.opts.scenario).is_file()
                        else self.opts.scenario,
                        "seed": str(self.seed),
                    },
                ).attach(mon_bb, "**")
            m = self.monitor
            mon_bb.watch("dacle/alarms/*", m.on_alarm)
            mon_bb.watch(keys.DACLE_EVENTS, m.on_event)
            mon_bb.watch(keys.DACLE_GRID, m.on_grid)
            mon_bb.watch("uav/*/pose", m.on_pose)
            mon_bb.watch("aiip/*/*/stabilized", m.on_stabilized)
            mon_bb.watch(keys.uav_frame("karma", "left"), m.on_overview)
            mon_bb.watch(keys.uav_frame("heliv", "ir"), m.on_heliv_frame)

            # DACLE: everything the vehicles and the AIIPs sense, up to each step
            aiip_names = [f"aiip-{u}-{c}" for u, c in FIRE_CAMERAS if u in world.vehicles]
            dacle_bb = mesh.node("dacle")
            dacle = DacleNode(
                dacle_bb,
                dacle_config(self.scenario),
                dem=world.dem,
                state_dir=self.out / "dacle_state",
                fsync=False,
                barrier=StepBarrier(
                    dacle_bb,
                    "dacle",
                    ["sim", *aiip_names],
                    consumes=lambda k: k.endswith("/firesensor") or k.startswith("aiip/"),
                ),
            ).start()
            stoppers.append(dacle.stop)

            # one AIIP per fire camera (on board or on the ground: only the process moves)
            for uav, cam in FIRE_CAMERAS:
                if uav not in world.vehicles:
                    continue
                name = f"aiip-{uav}-{cam}"
                bb = mesh.node(name)
                kind = world.vehicles[uav].model.camera(cam).info.kind
                detector = FireDetector.load("ir" if kind == "ir" else "visual")
                frame_key = keys.uav_frame(uav, cam)
                node = AiipNode(
                    bb,
                    uav,
                    cam,
                    FrameProcessor(detector, world.dem),
                    barrier=StepBarrier(bb, name, ["sim"], consumes=lambda k, f=frame_key: k == f),
                ).start()
                stoppers.append(node.stop)

            # the control centre: events and poses of each step → tasks for the next
            cc_bb = mesh.node("control")
            centre = ControlCentre(
                area,
                world.ground_height,
                {name: v.model.type for name, v in world.vehicles.items()},
                search_altitude=self.scenario.search_altitude,
                search_spacing=self.scenario.search_spacing,
            )
            cc = ControlCentreNode(
                cc_bb,
                centre,
                barrier=StepBarrier(
                    cc_bb,
                    "control",
                    ["dacle", "sim"],
                    consumes=lambda k: k == keys.DACLE_EVENTS or k.endswith("/pose"),
                ),
            )
            boards = {name: mesh.node(name) for name in world.vehicles}
            sim_bb = mesh.node("sim")
            sim = SimulationNode(
                world,
                boards,
                sim_bb,
                speed=self.opts.speed,
                step=self.opts.step,
                barrier=StepBarrier(
                    sim_bb, "sim", ["control"], consumes=lambda k: k.endswith("/task")
                ),
            )
            cc.start()
            stoppers.append(cc.stop)
            sim.start()
            stoppers.insert(0, sim.stop)
            end_reason = self._supervise(world, centre)
        finally:
            for stop in stoppers:
                try:
                    stop()
                except Exception:  # noqa: BLE001 - shutting down must reach every node
                    log.exception("stopping a node failed")
            if recorder is not None:
                recorder.close()
            stats = {name: bb.stats() for name, bb in mesh.nodes.items()}
            mesh.close()
        wall = time.monotonic() - wall0
        summary = self._summary(world, wall, stats, recorder)
        summary["end"] = end_reason
        self._write_outputs(world, summary)
        return summary

    # ------------------------------------------------------------------ supervision

    def _supervise(self, world: World, centre: ControlCentre) -> str:
        """Wait for the mission to end; print progress every ~30 s of mission time."""
        last_print = -math.inf
        m = self.monitor
        while True:
            time.sleep(0.05)
            t = world.t
            stage = centre.stage
            if stage == "observation" and m.observing_since is None:
                m.observing_since = t
            if t - last_print >= 30.0:
                last_print = t
                with m.lock:
                    alarms = " ".join(
                        f"#{a.id}:{a.status[:4]} p={a.p:.2f}" for a in m.alarms.values()
                    )
                self._say(f"t={t:6.0f} s  stage={stage:<12} alarms: {alarms or '-'}")
            if m.observing_since is not None and t - m.observing_since >= self.opts.observe_time:
                with m.lock:
                    tentative = any(a.status == "tentative" for a in m.alarms.values())
                if not tentative:
                    return "observation done"
            if t >= self.opts.max_sim_time:
                return "time limit"

    # ------------------------------------------------------------------ results

    def _summary(
        self, world: World, wall: float, stats: dict[str, dict], recorder: McapRecorder | None
    ) -> dict[str, Any]:
        fires = world.fire_positions()
        alarms = []
        for a in sorted(self.monitor.alarms.values(), key=lambda a: a.id):
            err = None
            if len(fires):
                err = float(np.min(np.hypot(*(fires[:, :2] - a.position[:2]).T)))
            alarms.append(
                {
                    "id": a.id,
                    "status": a.status,
                    "p": float(a.p),
                    "position": [float(x) for x in a.position],
                    "std": [float(s) for s in np.sqrt(np.diag(a.cov))],
                    "error_m": err,
                    "sources": list(a.sources),
                }
            )
        messages = {
            ch: {
                "sent": sum(s["sent"][ch] for s in stats.values()),
                "received": sum(s["received"][ch] for n, s in stats.items() if n != "monitor"),
                "bytes": 0 if recorder is None else recorder.bytes_by_channel[i],
            }
            for i, ch in enumerate(CHANNELS)
        }
        return {
            "scenario": self.scenario.name,
            "seed": self.seed,
            "true_fires": [[float(x) for x in f] for f in fires],
            "alarms": alarms,
            "events": [
                {"t": float(e.t), "type": e.type, "alarm": e.alarm} for e in self.monitor.events
            ],
            "sim_time_s": float(world.t),
            "wall_time_s": float(wall),
            "messages": messages,
            "rejected": {n: s["rejected_total"] for n, s in stats.items()},
        }

    def _write_outputs(self, world: World, summary: dict[str, Any]) -> None:
        out = self.out
        (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        area = self.scenario.area
        fc = alarms_feature_collection(
            summary["alarms"], (area.origin_e, area.origin_n), area.utm_zone, north=area.utm_north
        )
        (out / "alarms.geojson").write_text(json.dumps(fc, indent=2) + "\n")
        if not self.opts.report:
            return
        videos = self._write_videos()
        history = self.monitor.history
        history.true_fires = [np.asarray(f) for f in summary["true_fires"]]
        history.frames = self._figure_frames(world)
        history.mosaic = self._mosaic()
        write_report(out, summary, history, videos)

    def _write_videos(self) -> list[str]:
        names = []
        for name, frames in sorted(self.monitor.stabilized.items()):
            if not frames:
                continue
            h, w = frames[0].shape[:2]
            path = self.out / f"stabilized_{name}.mp4"
            writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 2.0, (w, h))
            for f in frames:
                writer.write(f)
            writer.release()
            names.append(path.name)
        return names

    def _mosaic(self) -> np.ndarray | None:
        from aiip.mosaic import build_mosaic

        images = self.monitor.overview[::2][:12]
        if len(images) < 2:
            return None
        try:
            return build_mosaic(images).image
        except ValueError as exc:  # no overlap between overview images: report it, go on
            log.warning("overview mosaic failed: %s", exc)
            return None

    def _figure_frames(self, world: World) -> list[tuple[str, np.ndarray]]:
        """Figure 16: Heliv IR frames at the alarms, segmented, with the alarms projected."""
        from comets_core import frames as fr
        from comets_core.messages import Frame

        detector = FireDetector.load("ir")
        picked: list[tuple[str, np.ndarray]] = []
        samples = self.monitor.sample_frames
        final = list(self.monitor.alarms.values())
        for _, value in samples[:: max(1, len(samples) // 6)][:6]:
            f = Frame.from_dict(value)
            grey = cv2.imdecode(np.frombuffer(f.jpeg, np.uint8), cv2.IMREAD_GRAYSCALE)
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


def format_table(summary: dict[str, Any]) -> str:
    """The final table in the layout of the paper's Table II."""
    fires = summary["true_fires"]
    lines = [
        "true fire (E, N, H):  " + "; ".join(", ".join(f"{x:.2f}" for x in f) for f in fires),
        f"{'alarm':>5}  {'status':<10} {'p':>5}  {'estimate E, N, H (m)':<28} "
        f"{'σ E, N, H (m)':<20} {'error (m)':>9}",
    ]
    for a in summary["alarms"]:
        err = "-" if a["error_m"] is None else f"{a['error_m']:.2f}"
        lines.append(
            f"{a['id']:>5}  {a['status']:<10} {a['p']:>5.2f}  "
            f"{', '.join(f'{x:.2f}' for x in a['position']):<28} "
            f"{', '.join(f'{x:.2f}' for x in a['std']):<20} {err:>9}"
        )
    lines.append(
        f"simulated {summary['sim_time_s']:.0f} s in {summary['wall_time_s']:.1f} s "
        f"({summary['sim_time_s'] / max(summary['wall_time_s'], 1e-9):.1f}× real time)"
    )
    return "\n".join(lines)


def run_mission(options: MissionOptions) -> dict[str, Any]:
    return Mission(options).run()
