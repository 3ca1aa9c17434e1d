"""The simulated world, steppable in-process: ``World.step(dt)`` returns what each vehicle sensed.

A :class:`World` holds a scenario's terrain (and the mission :class:`~comets_core.dem.DEM`),
its fires and UV sources, and the fleet (:mod:`uav_sim.vehicles`). Each step advances the
vehicles at ``physics_dt`` and emits, on their own schedules, poses (``pose_period``),
fire-sensor readings (every 2 s, paper §2.1) and camera frames (each camera's period, rendered
from the *true* pose, stamped with the navigation *estimate*, JPEG at the channel's quality,
with the ground-truth fire mask). The same seed gives the same mission. The blackboard nodes
(:mod:`uav_sim.node`) only move these messages; the mission can also run without them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from comets_core.dem import DEM
from comets_core.frames import camera_pose
from comets_core.messages import CameraInfo, FireSensorReading, Frame, Pose, Task
from uav_sim.firesensor import read_sensor, uv_sources
from uav_sim.render import Renderer, encode_jpeg, encode_mask_png, place_fires
from uav_sim.scenario import Scenario, load_scenario
from uav_sim.terrain import TerrainRasters, build_terrain, scenario_dem
from uav_sim.vehicles import Vehicle, VehicleModel, vehicle_model


@dataclass
class Sensed:
    """What the fleet sensed during one :meth:`World.step` (in sensing-time order per kind)."""

    t: float
    poses: list[Pose] = field(default_factory=list)
    readings: list[FireSensorReading] = field(default_factory=list)
    frames: list[Frame] = field(default_factory=list)
    raw_frames: list[RawFrame] = field(default_factory=list)


@dataclass(frozen=True)
class RawFrame:
    """A rendered frame not yet compressed: what a camera behind an adaptive image channel
    senses (:mod:`uav_sim.image_channel`; the vehicle node cuts, scales and encodes it).
    ``tracking``: the gimbal is pointed at the task's target (so the target is at the centre)."""

    t: float
    uav: str
    cam: str
    image: np.ndarray
    fire_mask: np.ndarray
    camera: CameraInfo
    pose: Pose
    tracking: bool


class World:
    """A running simulation of one scenario.

    Parameters
    ----------
    scenario
        a :class:`Scenario` or the name/path of one (``"lousa"``).
    seed
        overrides the scenario's seed (every random stream derives from it).
    cameras
        ``True`` renders every camera, ``False`` none, or a set of ``"uav/cam"`` names.
    pose_period, physics_dt
        seconds.
    idle_cameras
        ``False``: a vehicle whose task is ``idle`` sends no frames (its camera
        stream costs link bandwidth and ground processing for nothing).
    stream_tasks
        if given, cameras send frames only while their vehicle's task kind is one
        of these (the mission: images to confirm and observe, none during the UV sweep).
    models
        optional vehicle models by vehicle name (default: the presets of their types).
    terrain
        prebuilt rasters of this scenario (saves rebuilding them).
    exposure
        camera exposure time (s) for motion blur; 0 disables it.
    """

    def __init__(
        self,
        scenario: Scenario | str,
        *,
        seed: int | None = None,
        cameras: bool | set[str] = True,
        pose_period: float = 0.2,
        physics_dt: float = 0.1,
        models: dict[str, VehicleModel] | None = None,
        terrain: TerrainRasters | None = None,
        idle_cameras: bool = True,
        exposure: float = 0.0,
        stream_tasks: set[str] | None = None,
    ) -> None:
        self.scenario = load_scenario(scenario) if isinstance(scenario, str) else scenario
        if pose_period <= 0 or physics_dt <= 0:
            raise ValueError("pose_period and physics_dt must be positive")
        self.seed = self.scenario.seed if seed is None else int(seed)
        self.terrain = terrain if terrain is not None else build_terrain(self.scenario)
        self.dem: DEM = scenario_dem(self.scenario, self.terrain)
        self.ground_height = self.terrain.heights.sample
        self.fires = place_fires(self.scenario.fires, self.ground_height)
        self.sources = uv_sources(self.scenario, self.ground_height)
        self.pose_period = pose_period
        self.idle_cameras = idle_cameras
        self.stream_tasks = None if stream_tasks is None else frozenset(stream_tasks)
        self.physics_dt = physics_dt
        self.t = 0.0
        root = np.random.SeedSequence(self.seed)
        streams = root.spawn(2 + len(self.scenario.vehicles))
        # Sensor and render noise are drawn per vehicle, from streams spawned off the shared
        # ones: a vehicle simulated alone (its own process in `comets launch`) then senses
        # exactly what it senses in the embedded mission.
        names = [spec.name for spec in self.scenario.vehicles]
        self._sensor_rng = {
            n: np.random.default_rng(ss)
            for n, ss in zip(names, streams[0].spawn(len(names)), strict=True)
        }
        self._render_rng = {
            n: np.random.default_rng(ss)
            for n, ss in zip(names, streams[1].spawn(len(names)), strict=True)
        }
        self.vehicles: dict[str, Vehicle] = {}
        models = models or {}
        for spec, ss in zip(self.scenario.vehicles, streams[2:], strict=True):
            model = models.get(spec.name) or vehicle_model(spec.type)
            z = float(self.ground_height(np.array([spec.start[0]]), np.array([spec.start[1]]))[0])
            start = np.array([spec.start[0], spec.start[1], z + spec.start[2]])
            self.vehicles[spec.name] = Vehicle(
                spec.name,
                model,
                start,
                spec.yaw,
                np.random.default_rng(ss),
                self.ground_height,
                wind=self.scenario.wind,  # helicopters hold against it, the airship drifts
            )
        self._cam_filter = cameras
        self._renderers: dict[tuple[str, str], Renderer] = {}
        self._next: dict[tuple[str, str], float] = {}
        for name, v in self.vehicles.items():
            self._next[(name, "pose")] = pose_period
            if v.model.fire_sensor is not None:
                self._next[(name, "firesensor")] = v.model.fire_sensor.period
            for cam in v.model.cameras:
                if self._camera_on(name, cam.name):
                    self._next[(name, cam.name)] = cam.period
        self.frame_count = 0
        #: cameras behind an adaptive image channel: ``gate(t)`` says whether a frame sensed
        #: at ``t`` goes out (rendered only then); theirs come raw, in ``Sensed.raw_frames``
        self.frame_gates: dict[tuple[str, str], Callable[[float], bool]] = {}
        if exposure < 0:
            raise ValueError(f"exposure must be >= 0 s, got {exposure}")
        self.exposure = float(exposure)
        self._last_cam: dict[tuple[str, str], tuple[float, np.ndarray]] = {}

    # ------------------------------------------------------------------ control

    def _camera_on(self, uav: str, cam: str) -> bool:
        f = self._cam_filter
        return bool(f) if isinstance(f, bool) else f"{uav}/{cam}" in f

    def set_task(self, task: Task) -> None:
        """Hand a task from the control centre to its vehicle."""
        if task.uav not in self.vehicles:
            raise KeyError(f"no vehicle {task.uav!r} in this world")
        self.vehicles[task.uav].set_task(task)

    def set_active(self, uav: str, active: bool) -> None:
        """A vehicle that is inactive (left the mission) neither moves nor senses; when it
        comes back its sensors resume on their period grids after now (no catch-up burst)."""
        v = self.vehicles[uav]
        if active and not v.active:
            for key in [k for k in self._next if k[0] == uav]:
                while self._next[key] <= self.t + 1e-9:
                    self._reschedule(key, self._period(key))
        v.active = active

    def _period(self, key: tuple[str, str]) -> float:
        v = self.vehicles[key[0]]
        if key[1] == "pose":
            return self.pose_period
        if key[1] == "firesensor":
            return v.model.fire_sensor.period
        return v.model.camera(key[1]).period

    def renderer(self, uav: str, cam: str) -> Renderer:
        key = (uav, cam)
        if key not in self._renderers:
            info = self.vehicles[uav].model.camera(cam).info
            self._renderers[key] = Renderer(self.terrain, self.fires, info)
        return self._renderers[key]

    # ------------------------------------------------------------------ stepping

    def step(self, dt: float) -> Sensed:
        """Advance ``dt`` seconds; return every pose, reading and frame sensed meanwhile."""
        if not dt > 0 or not math.isfinite(dt):
            raise ValueError(f"dt must be a positive number of seconds, got {dt}")
        out = Sensed(t=self.t + dt)
        end = self.t + dt
        while self.t < end - 1e-9:
            h = min(self.physics_dt, end - self.t)
            for v in self.vehicles.values():
                if v.active:
                    v.step(h)
            self.t += h
            self._sense(out)
        out.t = self.t
        return out

    def _sense(self, out: Sensed) -> None:
        t = self.t
        for name, v in self.vehicles.items():
            if not v.active:
                continue
            key = (name, "pose")
            if t >= self._next[key] - 1e-9:
                out.poses.append(v.pose(t))
                self._reschedule(key, self.pose_period)
            fs = v.model.fire_sensor
            if fs is not None and t >= self._next[(name, "firesensor")] - 1e-9:
                out.readings.append(self.fire_sensor_reading(name))
                self._reschedule((name, "firesensor"), fs.period)
            kind = "idle" if v.task is None else v.task.kind
            streaming = (self.idle_cameras or kind != "idle") and (
                self.stream_tasks is None or kind in self.stream_tasks
            )
            for cam in v.model.cameras:
                k = (name, cam.name)
                if k in self._next and t >= self._next[k] - 1e-9:
                    gate = self.frame_gates.get(k)
                    if streaming and gate is None:
                        out.frames.append(self.frame(name, cam.name))
                    elif streaming and gate(t):
                        out.raw_frames.append(self.raw_frame(name, cam.name))
                    self._reschedule(k, cam.period)

    def _reschedule(self, key: tuple[str, str], period: float) -> None:
        """Next sensing time on the ``period`` grid, skipping the slots missed while the
        vehicle was inactive (no burst of catch-up frames when it comes back)."""
        nxt = self._next[key] + period
        if nxt <= self.t + 1e-9:
            nxt += period * math.ceil((self.t + 1e-9 - nxt) / period + 1e-12)
        self._next[key] = nxt

    # ------------------------------------------------------------------ sensors

    def fire_sensor_reading(self, uav: str) -> FireSensorReading:
        """Marvin's UV reading now (physics from the true pose, FoV reported from the estimate)."""
        v = self.vehicles[uav]
        fs = v.model.fire_sensor
        if fs is None:
            raise ValueError(f"{uav} has no fire sensor")
        s = v.state
        _, _, R_true = fs.axis_world(s.attitude)
        value, detection, _ = read_sensor(
            fs, s.position, R_true, self.sources, self.t, self._sensor_rng[uav]
        )
        est = v.pose(self.t)
        yaw, pitch, _ = fs.axis_world(est.attitude)
        return FireSensorReading(
            t=self.t,
            uav=uav,
            value=value,
            detection=detection,
            position=est.position,
            yaw=yaw,
            pitch=pitch,
            max_range=fs.max_range,
            h_aperture=fs.h_aperture,
            v_aperture=fs.v_aperture,
            position_cov=est.cov[:3, :3].copy(),
        )

    def true_camera_pose(self, uav: str, cam: str) -> tuple[np.ndarray, np.ndarray]:
        """``(R_world_cam, C_world)`` of a camera at the vehicle's *true* pose."""
        v = self.vehicles[uav]
        info = v.model.camera(cam).info
        s = v.state
        return camera_pose(s.position, s.attitude, s.pan, s.tilt, info)

    def _render(self, uav: str, cam: str) -> tuple[np.ndarray, np.ndarray]:
        """The camera's image now (from the true pose, motion-blurred) and its fire mask."""
        v = self.vehicles[uav]
        setup = v.model.camera(cam)
        R, C = self.true_camera_pose(uav, cam)
        rendered = self.renderer(uav, cam).render(R, C, self.t, self._render_rng[uav])
        image = rendered.image
        if self.exposure > 0:
            prev = self._last_cam.get((uav, cam))
            if prev is not None and self.t > prev[0]:
                image = motion_blur(
                    image, setup.info, prev[1], R, self.exposure / (self.t - prev[0])
                )
            self._last_cam[(uav, cam)] = (self.t, R)
        self.frame_count += 1
        return image, rendered.fire_mask

    def frame(self, uav: str, cam: str) -> Frame:
        """Render one camera now into a :class:`~comets_core.messages.Frame` message."""
        v = self.vehicles[uav]
        setup = v.model.camera(cam)
        image, mask = self._render(uav, cam)
        return Frame(
            t=self.t,
            uav=uav,
            cam=cam,
            jpeg=encode_jpeg(image, setup.quality),
            quality=setup.quality,
            camera=setup.info,
            pose=v.pose(self.t),
            truth_mask=encode_mask_png(mask),
        )

    def raw_frame(self, uav: str, cam: str) -> RawFrame:
        """Render one camera now, uncompressed (for an adaptive image channel)."""
        v = self.vehicles[uav]
        image, mask = self._render(uav, cam)
        task = v.task
        tracking = bool(
            task is not None
            and task.target is not None
            and task.kind in ("hold", "observe", "goto_view", "overview")
        )
        return RawFrame(
            self.t, uav, cam, image, mask, v.model.camera(cam).info, v.pose(self.t), tracking
        )

    def fire_positions(self) -> np.ndarray:
        """Ground truth: (F, 3) fire base positions (evaluation only)."""
        return np.array([f.centre for f in self.fires]).reshape(-1, 3)


def motion_blur(
    image: np.ndarray,
    camera: CameraInfo,
    R_prev: np.ndarray,
    R_now: np.ndarray,
    fraction: float,
) -> np.ndarray:
    """Blur along the image motion of the optical axis during the exposure (rotation only).

    ``fraction`` is the exposure over the time between the two poses; the axis of the previous
    pose is projected into the current camera, and a line kernel of that length (times
    ``fraction``) is applied. Rotation dominates image motion for a UAV camera at tens of
    metres (a 60°/s gimbal slew moves the image 400 px/s, translation at 5 m/s from 50 m only
    ~40 px/s), so translation is neglected.
    """
    import cv2

    K = np.asarray(camera.K, np.float64)
    axis_prev = np.asarray(R_prev, np.float64)[:, 2]
    x = np.asarray(R_now, np.float64).T @ axis_prev  # previous axis in the current camera
    if x[2] <= 1e-3:
        return image
    du = K[0, 0] * x[0] / x[2]
    dv = K[1, 1] * x[1] / x[2]
    length = float(np.hypot(du, dv)) * fraction
    if length < 1.0:
        return image
    n = int(min(np.ceil(length), 31)) | 1
    kernel = np.zeros((n, n), np.float32)
    c = n // 2
    ang = np.arctan2(dv, du)
    for s in np.linspace(-c, c, 2 * n):  # loop over kernel samples (≤ 62), not pixels
        kernel[int(round(c + s * np.sin(ang))), int(round(c + s * np.cos(ang)))] = 1.0
    kernel /= kernel.sum()
    return cv2.filter2D(image, -1, kernel, borderType=cv2.BORDER_REPLICATE)
