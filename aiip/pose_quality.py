"""Measures that know their own quality: the pose's timing error in ``C_s``, fast turns dropped.

A frame is geolocated with the navigation estimate stamped at (about) its exposure. The pose
covariance ``C_s`` the vehicle sends is the error of the estimate *at the pose's own time*; it
says nothing of the offset between that time and the exposure, nor of the jitter of the
time-stamping. While the vehicle and its gimbal turn, a time error ``δ`` is a pose error
``ṡ·δ`` in every component at once (position by the velocity, attitude by the body rates, pan
and tilt by the gimbal rates): one common ``δ`` moves them together, so the inflation is the
rank-one ``C_s' = C_s + (σ_t² + Δt²) ṡ ṡᵀ`` with ``Δt`` the known pose/frame time offset and
``σ_t`` the time-stamping uncertainty. Being correlated, it lets a gimbal that counter-rotates a
body turn keep the line of sight steady (their errors cancel in the UT), while a camera swept
across a grazing scene gets the large ``C_m`` it deserves. The rates come from the camera's
previous pose (finite differences).

A frame whose line of sight turns faster than ``max_los_rate`` is **dropped** (no measures and
no view: no negative information either) with the reason ``fast_turn`` counted: at such rates
the rolling shutter, motion blur and the attitude filter's lag, none of them modelled in ``C_s``,
dominate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from comets_core import frames
from comets_core.messages import CameraInfo, Pose


@dataclass(frozen=True)
class PoseQuality:
    """Timing-error model of the navigation (s, rad/s)."""

    sync_std: float = 0.03  # s: time-stamping uncertainty between pose and exposure
    max_los_rate: float = math.radians(30.0)  # rad/s of the optical axis: faster frames dropped
    max_gap: float = 2.0  # s: poses further apart give no rate (first frame, outages)

    def __post_init__(self) -> None:
        if self.sync_std < 0 or self.max_los_rate <= 0 or self.max_gap <= 0:
            raise ValueError("PoseQuality: sync_std >= 0, max_los_rate > 0, max_gap > 0")


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + math.pi) % (2 * math.pi) - math.pi


def pose_state(pose: Pose) -> np.ndarray:
    """The 8-vector ``[E, N, U, roll, pitch, yaw, pan, tilt]`` of ``C_s``'s layout."""
    return np.array([*pose.position, *pose.attitude, pose.pan, pose.tilt], dtype=np.float64)


def pose_rates(prev: Pose, now: Pose) -> np.ndarray:
    """Finite-difference rate of every pose component (angles wrapped), per second."""
    dt = now.t - prev.t
    d = pose_state(now) - pose_state(prev)
    d[3:8] = _wrap(d[3:8])
    return d / dt


def los_rate(prev: Pose, now: Pose, camera: CameraInfo) -> float:
    """Angular rate (rad/s) of the camera's optical axis in the world between two poses."""
    axes = []
    for p in (prev, now):
        R, _ = frames.camera_pose(p.position, p.attitude, p.pan, p.tilt, camera)
        axes.append(np.asarray(R)[:, 2])  # optical axis (z of the optical frame)
    c = float(np.clip(axes[0] @ axes[1], -1.0, 1.0))
    return math.acos(c) / (now.t - prev.t)


def inflate(pose: Pose, rates: np.ndarray, offset: float, quality: PoseQuality) -> Pose:
    """``pose`` with ``C_s + (σ_t² + Δt²) ṡ ṡᵀ`` (module docstring)."""
    r = np.asarray(rates, dtype=np.float64).reshape(8)
    var = quality.sync_std**2 + float(offset) ** 2
    cov = np.asarray(pose.cov, dtype=np.float64) + var * np.outer(r, r)
    return replace(pose, cov=0.5 * (cov + cov.T))


class PoseQualityCheck:
    """Per camera: rates from the previous frame's pose, the inflated pose, or a drop reason."""

    def __init__(self, quality: PoseQuality | None = None) -> None:
        self.quality = quality or PoseQuality()
        self._prev: Pose | None = None
        self.dropped: dict[str, int] = {}
        self.last_los_rate: float | None = None

    def check(self, pose: Pose, camera: CameraInfo, frame_t: float) -> tuple[Pose | None, str]:
        """``(pose to geolocate with, "")``, or ``(None, reason)`` for a frame to drop."""
        q = self.quality
        prev, self._prev = self._prev, pose
        self.last_los_rate = None
        if prev is None or not 0.0 < pose.t - prev.t <= q.max_gap:
            return pose, ""  # no rate known: C_s as sent
        self.last_los_rate = los_rate(prev, pose, camera)
        if self.last_los_rate > q.max_los_rate:
            self.dropped["fast_turn"] = self.dropped.get("fast_turn", 0) + 1
            return None, "fast_turn"
        return inflate(pose, pose_rates(prev, pose), frame_t - pose.t, q), ""
