"""aiip.pose_quality: timing error in C_s makes a turning camera's C_m honest; fast turns are
dropped with their reason; a gimbal that counter-rotates a body turn keeps its line of sight."""

from __future__ import annotations

import math

import numpy as np

from aiip.geolocation import geolocate_blob, geolocate_pixel
from aiip.pose_quality import PoseQuality, PoseQualityCheck, inflate, los_rate, pose_rates
from comets_core import frames
from comets_core.dem import hilly_dem
from comets_core.messages import CameraInfo, Pose

FLAT = hilly_dem(3000.0, 5.0, amplitude=3.0, seed=7, height_std=0.1)
CAM = CameraInfo("ir", 320, 240, frames.pinhole_K(320, 240, math.radians(40.0)), np.zeros(5))
CS = np.diag([0.01, 0.01, 0.01, *np.radians([0.1, 0.1, 0.1, 0.05, 0.05]) ** 2])


def _pose(t: float, yaw: float, pan: float = 0.0, tilt: float = -0.5) -> Pose:
    return Pose(t, "heliv", np.array([0.0, 0.0, 40.0]), np.array([0.0, 0.0, yaw]), pan, tilt, CS)


def test_timing_error_while_turning_is_in_the_covariance() -> None:
    """A camera panning at 25°/s, exposure and pose stamp off by δ ~ N(0, 30 ms): with C_s as
    sent the error is far outside C_m; with the inflation it is χ²-consistent."""
    rng = np.random.default_rng(0)
    q = PoseQuality(sync_std=0.03)
    rate = math.radians(25.0)
    centre = np.array([160.0, 120.0])
    nees = {"as sent": [], "inflated": []}
    for k in range(150):
        t = 1.0 + 0.5 * k
        yaw = rate * t
        prev, now = _pose(t - 0.5, yaw - 0.5 * rate), _pose(t, yaw)
        delta = rng.normal(0.0, q.sync_std)
        true_pose = _pose(t + delta, yaw + rate * delta)
        truth, ok = geolocate_pixel(centre, true_pose, CAM, FLAT)
        assert ok
        for name, pose in (
            ("as sent", now),
            ("inflated", inflate(now, pose_rates(prev, now), 0.0, q)),
        ):
            geo = geolocate_blob(centre, np.eye(2) * 0.25, pose, CAM, FLAT)
            e = geo.position[:2] - truth[:2]
            nees[name].append(float(e @ np.linalg.solve(geo.cov[:2, :2], e)))
    assert np.mean(nees["as sent"]) > 10.0
    assert np.mean(nees["inflated"]) < 3.0 and np.mean(np.array(nees["inflated"]) <= 5.991) > 0.9


def test_fast_turns_are_dropped_and_counted() -> None:
    check = PoseQualityCheck(PoseQuality(max_los_rate=math.radians(30.0)))
    pose, reason = check.check(_pose(0.0, 0.0), CAM, 0.0)
    assert pose is not None and reason == ""  # no rate known yet: C_s as sent
    pose, reason = check.check(_pose(0.5, math.radians(10.0)), CAM, 0.5)  # 20°/s
    assert pose is not None and reason == "" and np.trace(pose.cov) > np.trace(CS)
    pose, reason = check.check(_pose(1.0, math.radians(35.0)), CAM, 1.0)  # 50°/s
    assert pose is None and reason == "fast_turn" and check.dropped == {"fast_turn": 1}


def test_a_counter_rotating_gimbal_keeps_the_line_of_sight() -> None:
    a, b = _pose(0.0, 0.0, 0.0), _pose(0.5, math.radians(22.5), -math.radians(22.5))
    assert los_rate(a, b, CAM) < math.radians(1.0)  # 45°/s body turn, steady camera
    check = PoseQualityCheck()
    check.check(a, CAM, 0.0)
    pose, reason = check.check(b, CAM, 0.5)
    assert reason == ""
    centre = np.array([160.0, 120.0])
    plain = geolocate_blob(centre, np.eye(2) * 0.25, b, CAM, FLAT).cov
    inflated = geolocate_blob(centre, np.eye(2) * 0.25, pose, CAM, FLAT).cov
    # the rank-one inflation moves yaw and pan together: they cancel on the line of sight
    assert np.trace(inflated[:2, :2]) < 1.2 * np.trace(plain[:2, :2])
