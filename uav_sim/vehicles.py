"""The heterogeneous fleet of paper §2.1: kinematics, pan-tilt, navigation errors, task following.

- **Marvin** (TU Berlin helicopter): UV fire sensor (:mod:`uav_sim.firesensor`), a photo camera
  (Canon S40) on its pan-tilt unit.
- **Heliv** (GRVC helicopter): infrared 7-14 µm non-thermal camera and a 320×240 visual camera on
  a pan-tilt unit with encoders.
- **Karma** (LAAS airship): a down-looking stereo bench (two visual cameras) for overview images.

Kinematics are point-mass with limits: helicopters command a ground velocity (speed, climb and
acceleration limited) and turn their heading at a limited rate; their attitude is the tilt
needed for the commanded acceleration and to hold against the wind. The airship can only push
along its heading (turn-rate limited), so the wind drifts it: its ground velocity is its air
velocity plus the wind (with seeded gusts). Navigation errors are first-order Gauss-Markov
processes with the stationary standard deviations of :class:`NavErrorModel` (DGPS position, IMU
attitude, pan/tilt encoders); each :class:`~comets_core.messages.Pose` carries the truth, the
estimate (truth + error) and ``C_s`` = the diagonal of those variances.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from comets_core.frames import pan_tilt_towards, pinhole_K
from comets_core.messages import CameraInfo, Pose, Task
from uav_sim.firesensor import FireSensorModel

G = 9.81


def _wrap(a: np.ndarray | float) -> np.ndarray | float:
    return (
        (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi
        if isinstance(a, np.ndarray)
        else ((a + math.pi) % (2 * math.pi) - math.pi)
    )


@dataclass(frozen=True)
class NavErrorModel:
    """Stationary 1-σ errors (m, rad) and correlation times (s) of the navigation estimate."""

    pos_std: tuple[float, float, float] = (0.4, 0.4, 0.7)  # DGPS E, N, U
    att_std: tuple[float, float, float] = tuple(math.radians(x) for x in (0.5, 0.5, 1.5))
    enc_std: tuple[float, float] = (math.radians(0.3), math.radians(0.3))  # pan, tilt
    pos_tau: float = 30.0
    att_tau: float = 20.0
    enc_tau: float = 5.0

    @property
    def std(self) -> np.ndarray:
        return np.array([*self.pos_std, *self.att_std, *self.enc_std], np.float64)

    @property
    def tau(self) -> np.ndarray:
        return np.array([self.pos_tau] * 3 + [self.att_tau] * 3 + [self.enc_tau] * 2)

    def cov(self) -> np.ndarray:
        """``C_s`` (8×8 over POSE_STATE): the stationary covariance of the error processes."""
        return np.diag(self.std**2)


@dataclass(frozen=True)
class CameraSetup:
    """One camera: intrinsics/mounting, frame period (s), channel JPEG quality."""

    name: str
    info: CameraInfo
    period: float = 0.5
    quality: int = 75


@dataclass(frozen=True)
class VehicleModel:
    type: str
    airship: bool
    max_speed: float  # m/s (air speed for the airship)
    max_accel: float  # m/s²
    max_climb: float  # m/s
    max_yaw_rate: float  # rad/s
    gimbal: bool
    gimbal_rate: float  # rad/s
    default_tilt: float  # rad, when no target to look at
    cameras: tuple[CameraSetup, ...]
    fire_sensor: FireSensorModel | None
    nav: NavErrorModel
    vibration_std: float = math.radians(0.3)  # true attitude jitter (rotor vibration)
    gust_std: float = 0.0  # m/s, airship wind gusts (Gauss-Markov, 20 s)

    def camera(self, name: str) -> CameraSetup:
        for c in self.cameras:
            if c.name == name:
                return c
        raise KeyError(f"{self.type} has no camera {name!r}")


def _cam(kind: str, w: int, h: int, hfov_deg: float, **kw: object) -> CameraInfo:
    return CameraInfo(
        kind=kind,
        width=w,
        height=h,
        K=pinhole_K(w, h, math.radians(hfov_deg)),
        dist=np.array([-0.08, 0.01, 0.0, 0.0, 0.0]) if kind != "ir" else np.zeros(5),
        **kw,
    )


def vehicle_model(vtype: str) -> VehicleModel:
    """The preset of ``"marvin"``, ``"heliv"`` or ``"karma"`` (values chosen to be plausible for
    small UAVs of 2004; the paper gives no figures)."""
    if vtype == "marvin":
        return VehicleModel(
            type="marvin",
            airship=False,
            max_speed=5.0,
            max_accel=1.5,
            max_climb=2.0,
            max_yaw_rate=math.radians(40.0),
            gimbal=True,
            gimbal_rate=math.radians(60.0),
            default_tilt=math.radians(-45.0),
            cameras=(CameraSetup("photo", _cam("photo", 320, 240, 50.0), period=2.0, quality=85),),
            fire_sensor=FireSensorModel(),
            nav=NavErrorModel(),
        )
    if vtype == "heliv":
        return VehicleModel(
            type="heliv",
            airship=False,
            max_speed=6.0,
            max_accel=2.0,
            max_climb=2.5,
            max_yaw_rate=math.radians(45.0),
            gimbal=True,
            gimbal_rate=math.radians(60.0),
            default_tilt=math.radians(-35.0),
            cameras=(
                CameraSetup("ir", _cam("ir", 320, 240, 40.0), period=0.5, quality=75),
                CameraSetup(
                    "visual",
                    _cam("visual", 320, 240, 45.0, mount_offset=np.array([0.0, -0.08, 0.0])),
                    period=0.5,
                    quality=75,
                ),
            ),
            fire_sensor=None,
            nav=NavErrorModel(
                pos_std=(0.5, 0.5, 0.9), att_std=tuple(math.radians(x) for x in (0.6, 0.6, 2.0))
            ),
        )
    if vtype == "karma":
        nadir = np.array([0.0, 0.0, -1.0])
        return VehicleModel(
            type="karma",
            airship=True,
            max_speed=3.0,
            max_accel=0.3,
            max_climb=1.0,
            max_yaw_rate=math.radians(6.0),
            gimbal=False,
            gimbal_rate=0.0,
            default_tilt=-math.pi / 2,
            cameras=tuple(
                CameraSetup(
                    n,
                    _cam("visual", 320, 240, 60.0, mount_offset=nadir + np.array([0.0, y, 0.0])),
                    period=2.0,
                    quality=75,
                )
                for n, y in (("left", 0.35), ("right", -0.35))
            ),
            fire_sensor=None,
            nav=NavErrorModel(
                pos_std=(0.8, 0.8, 1.2),
                att_std=tuple(math.radians(x) for x in (0.8, 0.8, 3.0)),
                enc_std=(math.radians(0.05), math.radians(0.05)),  # fixed mount, no encoder
            ),
            vibration_std=math.radians(0.1),
            gust_std=0.8,
        )
    raise ValueError(f"unknown vehicle type {vtype!r}; known: marvin, heliv, karma")


@dataclass
class VehicleState:
    """The true kinematic state (mutable, advanced by :meth:`Vehicle.step`)."""

    position: np.ndarray
    velocity: np.ndarray
    yaw: float
    pan: float = 0.0
    tilt: float = 0.0
    attitude: np.ndarray = field(default_factory=lambda: np.zeros(3))


class Vehicle:
    """One simulated UAV: follows its :class:`~comets_core.messages.Task`, produces poses.

    ``ground_height(e, n)`` gives terrain heights (for the minimum clearance). ``rng`` drives
    the navigation errors, vibration and gusts (seeded by the world).
    """

    ACCEPT_RADIUS = 3.0
    MIN_CLEARANCE = 5.0

    def __init__(
        self,
        name: str,
        model: VehicleModel,
        start: np.ndarray,
        yaw: float,
        rng: np.random.Generator,
        ground_height: Callable[[np.ndarray, np.ndarray], np.ndarray],
        wind: np.ndarray | None = None,
    ) -> None:
        self.name = name
        self.model = model
        self.rng = rng
        self.ground_height = ground_height
        self.wind = np.zeros(2) if wind is None else np.asarray(wind, np.float64)
        self.gust = np.zeros(2)
        tilt0 = model.default_tilt
        self.state = VehicleState(
            position=np.asarray(start, np.float64).copy(), velocity=np.zeros(3), yaw=yaw, tilt=tilt0
        )
        self.nav_error = model.nav.std * rng.standard_normal(8)
        self.task = Task(t=0.0, uav=name, kind="idle")
        self.wp_index = 0
        self.hold_point = self.state.position.copy()
        self.active = True

    # ------------------------------------------------------------------ tasks

    def set_task(self, task: Task) -> None:
        """Adopt a new task; waypoints restart from the first one."""
        if task.uav != self.name:
            raise ValueError(f"task for {task.uav!r} given to {self.name!r}")
        self.task = task
        self.wp_index = 0
        self.hold_point = self.state.position.copy()

    @property
    def task_done(self) -> bool:
        return self.task.kind in ("idle",) or (
            self.task.kind == "search" and self.wp_index >= len(self.task.waypoints)
        )

    def _goal(self) -> np.ndarray:
        wps = self.task.waypoints
        if self.task.kind == "idle" or len(wps) == 0:
            return self.hold_point
        if self._loops():
            return wps[self.wp_index % len(wps)]
        if self.wp_index >= len(wps):
            return wps[-1]
        return wps[self.wp_index]

    def _loops(self) -> bool:
        """An overview ring, or an observation orbit, is flown round and round."""
        return self.task.kind == "overview" or (
            self.task.kind == "observe" and len(self.task.waypoints) > 1
        )

    def _advance_waypoint(self) -> None:
        wps = self.task.waypoints
        if len(wps) == 0 or self.task.kind == "idle":
            return
        goal = self._goal()
        # The airship's drift makes a tight radius unreachable: accept within twice as far.
        radius = self.ACCEPT_RADIUS * (3.0 if self.model.airship else 1.0)
        if np.linalg.norm(goal - self.state.position) < radius:
            if self._loops():
                self.wp_index += 1
            elif self.wp_index < len(wps) - 1 or self.task.kind == "search":
                self.wp_index = min(self.wp_index + 1, len(wps))

    # ------------------------------------------------------------------ dynamics

    def step(self, dt: float) -> None:
        """Advance the true state by ``dt`` seconds (call with dt ≤ ~0.5 s)."""
        if dt <= 0:
            raise ValueError(f"dt must be positive, got {dt}")
        m, s = self.model, self.state
        self._advance_waypoint()
        goal = self._goal().copy()
        ground = float(self.ground_height(np.array([s.position[0]]), np.array([s.position[1]]))[0])
        goal[2] = max(goal[2], ground + self.MIN_CLEARANCE)
        delta = goal - s.position
        dist_h = float(np.hypot(delta[0], delta[1]))
        # Speed profile that can stop at the goal with the acceleration limit.
        v_h = (
            min(m.max_speed, math.sqrt(2.0 * 0.7 * m.max_accel * dist_h)) if dist_h > 0.05 else 0.0
        )
        v_des = np.zeros(3)
        if dist_h > 1e-6:
            v_des[:2] = delta[:2] / dist_h * v_h
        v_des[2] = float(np.clip(0.5 * delta[2], -m.max_climb, m.max_climb))

        if m.gust_std:
            phi = math.exp(-dt / 20.0)
            self.gust = phi * self.gust + math.sqrt(
                1 - phi**2
            ) * m.gust_std * self.rng.standard_normal(2)
        wind = self.wind + self.gust

        if m.airship:
            self._step_airship(dt, v_des, wind)
        else:
            self._step_helicopter(dt, v_des, wind)
        self._step_gimbal(dt)
        self._step_nav_errors(dt)

    def _desired_yaw(self, v_des: np.ndarray) -> float:
        target = self.task.target
        s = self.state
        if target is not None and self.task.kind in ("hold", "observe", "goto_view"):
            near = float(np.linalg.norm(self._goal()[:2] - s.position[:2])) < 10.0
            if near or self.task.kind != "goto_view":
                d = np.asarray(target) - s.position
                return math.atan2(d[1], d[0])
        if float(np.hypot(v_des[0], v_des[1])) > 0.5:
            return math.atan2(v_des[1], v_des[0])
        return s.yaw

    def _step_helicopter(self, dt: float, v_des: np.ndarray, wind: np.ndarray) -> None:
        m, s = self.model, self.state
        acc = (v_des - s.velocity) / 1.0
        n = float(np.linalg.norm(acc))
        if n > m.max_accel:
            acc *= m.max_accel / n
        s.velocity = s.velocity + acc * dt
        s.position = s.position + s.velocity * dt
        yaw_des = self._desired_yaw(v_des)
        dyaw = _wrap(yaw_des - s.yaw)
        s.yaw = float(_wrap(s.yaw + np.clip(dyaw, -m.max_yaw_rate * dt, m.max_yaw_rate * dt)))
        # Tilt the rotor disc for the horizontal force: acceleration plus drag against the wind.
        force = acc[:2] + 0.08 * (s.velocity[:2] - np.r_[wind])
        c, sn = math.cos(s.yaw), math.sin(s.yaw)
        a_fwd = c * force[0] + sn * force[1]
        a_left = -sn * force[0] + c * force[1]
        pitch = -math.atan2(a_fwd, G)  # nose down to accelerate forward (pitch > 0 nose up)
        roll = -math.atan2(a_left, G)  # roll > 0 lowers the right side: pushes right
        vib = m.vibration_std * self.rng.standard_normal(2)
        s.attitude = np.array([roll + vib[0], pitch + vib[1], s.yaw])

    def _step_airship(self, dt: float, v_des: np.ndarray, wind: np.ndarray) -> None:
        m, s = self.model, self.state
        air_des = v_des[:2] - wind  # air velocity that would give the wanted ground velocity
        speed_des = float(np.hypot(*air_des))
        if speed_des > 0.2:
            yaw_des = math.atan2(air_des[1], air_des[0])
        else:
            yaw_des = math.atan2(-wind[1], -wind[0]) if np.hypot(*wind) > 0.2 else s.yaw
        dyaw = _wrap(yaw_des - s.yaw)
        s.yaw = float(_wrap(s.yaw + np.clip(dyaw, -m.max_yaw_rate * dt, m.max_yaw_rate * dt)))
        heading = np.array([math.cos(s.yaw), math.sin(s.yaw)])
        air_now = s.velocity[:2] - wind
        u_now = float(air_now @ heading)
        u_des = float(np.clip(air_des @ heading, 0.0, m.max_speed))
        u = u_now + float(np.clip(u_des - u_now, -m.max_accel * dt, m.max_accel * dt))
        vz = s.velocity[2] + float(
            np.clip(v_des[2] - s.velocity[2], -m.max_accel * dt, m.max_accel * dt)
        )
        s.velocity = np.array([*(u * heading + wind), vz])
        s.position = s.position + s.velocity * dt
        vib = m.vibration_std * self.rng.standard_normal(2)
        s.attitude = np.array([vib[0], vib[1], s.yaw])

    def _step_gimbal(self, dt: float) -> None:
        m, s = self.model, self.state
        if not m.gimbal:
            s.pan, s.tilt = 0.0, m.default_tilt
            return
        target = self.task.target
        if target is not None and self.task.kind in ("hold", "observe", "goto_view", "overview"):
            pan_des, tilt_des = pan_tilt_towards(s.position, s.attitude, np.asarray(target))
            pan_des, tilt_des = float(pan_des), float(tilt_des)
        else:
            pan_des, tilt_des = 0.0, m.default_tilt
        tilt_des = float(np.clip(tilt_des, -math.pi / 2, math.radians(10.0)))
        lim = m.gimbal_rate * dt
        s.pan = float(_wrap(s.pan + np.clip(_wrap(pan_des - s.pan), -lim, lim)))
        s.tilt = float(s.tilt + np.clip(tilt_des - s.tilt, -lim, lim))

    def _step_nav_errors(self, dt: float) -> None:
        nav = self.model.nav
        phi = np.exp(-dt / nav.tau)
        self.nav_error = phi * self.nav_error + np.sqrt(
            1 - phi**2
        ) * nav.std * self.rng.standard_normal(8)

    # ------------------------------------------------------------------ outputs

    def pose(self, t: float) -> Pose:
        """The navigation estimate at time ``t`` with its truth and ``C_s`` (paper §3.2)."""
        s, e = self.state, self.nav_error
        att_est = s.attitude + e[3:6]
        att_est[2] = _wrap(att_est[2])
        return Pose(
            t=float(t),
            uav=self.name,
            position=s.position + e[:3],
            attitude=att_est,
            pan=float(_wrap(s.pan + e[6])),
            tilt=float(s.tilt + e[7]),
            cov=self.model.nav.cov(),
            true_position=s.position.copy(),
            true_attitude=s.attitude.copy(),
            true_pan=float(s.pan),
            true_tilt=float(s.tilt),
        )


def with_cameras(model: VehicleModel, **periods: float) -> VehicleModel:
    """A copy of ``model`` with some camera periods changed (e.g. ``ir=1.0``)."""
    cams = tuple(replace(c, period=periods.get(c.name, c.period)) for c in model.cameras)
    return replace(model, cameras=cams)
