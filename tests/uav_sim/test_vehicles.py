from __future__ import annotations

import math

import numpy as np
import pytest

from comets_core.messages import Pose, Task
from uav_sim.vehicles import Vehicle, vehicle_model


def flat(e, n):
    return np.zeros(np.shape(e))


def _vehicle(vtype, seed=0, wind=None, start=(0.0, 0.0, 30.0)):
    return Vehicle(
        vtype,
        vehicle_model(vtype),
        np.array(start),
        0.0,
        np.random.default_rng(seed),
        flat,
        wind=wind,
    )


def test_helicopter_respects_speed_and_turn_limits_and_reaches_goal():
    v = _vehicle("marvin")
    v.set_task(Task(t=0, uav="marvin", kind="hold", waypoints=np.array([[-100.0, 50.0, 40.0]])))
    yaws, speeds = [], []
    for _ in range(800):
        v.step(0.1)
        yaws.append(v.state.yaw)
        speeds.append(np.linalg.norm(v.state.velocity[:2]))
    assert max(speeds) <= v.model.max_speed + 1e-6
    dyaw = np.abs(np.angle(np.exp(1j * np.diff(yaws))))
    assert dyaw.max() <= v.model.max_yaw_rate * 0.1 + 1e-9
    assert np.linalg.norm(v.state.position - [-100, 50, 40]) < 1.5


def test_search_waypoints_are_followed_in_order():
    v = _vehicle("heliv")
    wps = np.array([[30.0, 0.0, 30.0], [30.0, 30.0, 30.0], [0.0, 30.0, 30.0]])
    v.set_task(Task(t=0, uav="heliv", kind="search", waypoints=wps))
    visited = []
    for _ in range(1200):
        v.step(0.1)
        visited.append(v.wp_index)
    assert visited == sorted(visited) and v.task_done


def test_airship_drifts_when_wind_exceeds_its_speed():
    strong = _vehicle("karma", wind=np.array([5.0, 0.0]))
    strong.set_task(Task(t=0, uav="karma", kind="hold", waypoints=np.array([[0.0, 0.0, 30.0]])))
    for _ in range(600):
        strong.step(0.1)
    assert strong.state.position[0] > 50.0  # blown downwind although told to hold
    calm = _vehicle("karma", wind=np.array([1.0, 0.0]))
    calm.set_task(Task(t=0, uav="karma", kind="hold", waypoints=np.array([[0.0, 0.0, 30.0]])))
    for _ in range(1200):
        calm.step(0.1)
    assert np.linalg.norm(calm.state.position[:2]) < 15.0
    # Airship heading: into the wind when holding.
    assert abs(math.cos(calm.state.yaw) + 1.0) < 0.3


def test_pose_has_truth_estimate_and_consistent_covariance():
    v = _vehicle("marvin", seed=3)
    errs = []
    for k in range(3000):
        v.step(0.5)
        if k % 20 == 0:
            p = v.pose(k * 0.5)
            e = np.r_[
                p.position - p.true_position,
                p.attitude - p.true_attitude,
                p.pan - p.true_pan,
                p.tilt - p.true_tilt,
            ]
            errs.append(e)
    back = Pose.from_dict(p.to_dict())  # validates C_s (SPD) and the truth fields
    assert np.allclose(back.cov, v.model.nav.cov())
    errs = np.array(errs)
    nees = np.mean(np.sum(errs**2 / np.diag(p.cov), axis=1))
    assert 8 * 0.6 < nees < 8 * 1.5  # chi-square with 8 dof: mean 8


def test_gimbal_points_at_target():
    v = _vehicle("heliv")
    target = np.array([40.0, 40.0, 0.0])
    v.set_task(
        Task(t=0, uav="heliv", kind="observe", waypoints=np.array([[0, 0, 30.0]]), target=target)
    )
    for _ in range(100):
        v.step(0.1)
    from comets_core.frames import pan_tilt_towards

    pan, tilt = pan_tilt_towards(v.state.position, v.state.attitude, target)
    assert abs(v.state.pan - pan) < 0.05 and abs(v.state.tilt - tilt) < 0.05


def test_an_observation_orbit_is_flown_round_and_round():
    v = _vehicle("heliv")
    target = np.array([0.0, 0.0, 0.0])
    th = np.arange(8) * (2 * np.pi / 8)
    ring = np.column_stack([30 * np.cos(th), 30 * np.sin(th), np.full(8, 30.0)])
    v.set_task(Task(t=0, uav="heliv", kind="observe", waypoints=ring, target=target))
    turned, last = 0.0, None
    for _ in range(1600):  # 160 s: more than one lap of the 188 m circle at 6 m/s
        v.step(0.1)
        ang = math.atan2(v.state.position[1], v.state.position[0])
        if last is not None:
            turned += (ang - last + math.pi) % (2 * math.pi) - math.pi
        last = ang
    assert v.wp_index > len(ring)  # past the last waypoint, on to the first again
    assert turned > 2 * math.pi  # a full lap round the target


def test_bad_inputs():
    v = _vehicle("marvin")
    with pytest.raises(ValueError, match="dt"):
        v.step(0.0)
    with pytest.raises(ValueError, match="heliv"):
        v.set_task(Task(t=0, uav="heliv", kind="idle"))
    with pytest.raises(ValueError, match="unknown vehicle type"):
        vehicle_model("blimp")
