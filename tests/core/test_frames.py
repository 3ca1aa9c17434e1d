"""comets_core.frames against cv2.projectPoints and the conventions its docstring states."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from comets_core import frames
from comets_core.messages import CameraInfo


def _random_camera(rng: np.random.Generator) -> CameraInfo:
    f = rng.uniform(300, 900)
    K = np.array([[f, 0, rng.uniform(300, 340)], [0, f * rng.uniform(0.95, 1.05), 240], [0, 0, 1]])
    dist = np.array(
        [
            rng.uniform(-0.3, 0.1),
            rng.uniform(-0.05, 0.1),
            rng.uniform(-1e-3, 1e-3),
            rng.uniform(-1e-3, 1e-3),
            rng.uniform(-0.01, 0.01),
        ]
    )
    small = cv2.Rodrigues(rng.normal(0, 0.02, 3))[0]
    return CameraInfo(
        kind="visual",
        width=640,
        height=480,
        K=K,
        dist=dist,
        mount=small,
        mount_offset=rng.normal(0, 0.3, 3),
    )


def test_project_matches_cv2_for_many_random_poses() -> None:
    rng = np.random.default_rng(1)
    for _ in range(200):
        cam = _random_camera(rng)
        pos = rng.uniform(-500, 500, 3) + [0, 0, 100]
        att = rng.uniform([-0.4, -0.4, -np.pi], [0.4, 0.4, np.pi])
        pan, tilt = rng.uniform(-np.pi, np.pi), rng.uniform(-1.5, 0.2)
        R, C = frames.camera_pose(pos, att, pan, tilt, cam)
        # points in front of the camera, inside a modest field of view
        d_cam = np.column_stack([rng.uniform(-0.5, 0.5, (50, 2)), np.ones(50)])
        pts = C + (d_cam * rng.uniform(5, 400, (50, 1))) @ R.T
        uv, front = frames.project(pts, R, C, cam.K, cam.dist)
        rvec, tvec = frames.rvec_tvec(R, C)
        ref, _ = cv2.projectPoints(pts, rvec, tvec, cam.K, cam.dist)
        assert front.all()
        np.testing.assert_allclose(uv, ref.reshape(-1, 2), atol=1e-6)


def test_project_vectorized_over_poses_equals_per_pose() -> None:
    rng = np.random.default_rng(2)
    n = 16
    pos = rng.uniform(-100, 100, (n, 3)) + [0, 0, 80]
    att = rng.uniform(-0.3, 0.3, (n, 3))
    pan, tilt = rng.uniform(-1, 1, n), rng.uniform(-1.4, -0.3, n)
    R, C = frames.camera_pose(pos, att, pan, tilt)
    pts = rng.uniform(-200, 200, (n, 30, 3)) * [1, 1, 0]
    K = frames.pinhole_K(640, 480, np.radians(60))
    uv, front = frames.project(pts, R, C, K, [0.1, -0.02, 0, 0, 0])
    for i in range(n):
        uv_i, front_i = frames.project(pts[i], R[i], C[i], K, [0.1, -0.02, 0, 0, 0])
        np.testing.assert_array_equal(front[i], front_i)
        np.testing.assert_allclose(uv[i][front_i], uv_i[front_i], rtol=0, atol=1e-9)
        assert np.isnan(uv[i][~front_i]).all()


def test_pixel_rays_invert_projection_and_match_undistort_points() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        cam = _random_camera(rng)
        R, C = frames.camera_pose(
            rng.normal(0, 50, 3), rng.uniform(-0.3, 0.3, 3), rng.uniform(-3, 3), -0.7, cam
        )
        uv = rng.uniform([20, 20], [620, 460], (40, 2))
        rays = frames.pixel_rays(uv, R, cam.K, cam.dist)
        np.testing.assert_allclose(np.linalg.norm(rays, axis=1), 1.0, atol=1e-12)
        back, front = frames.project(C + 37.0 * rays, R, C, cam.K, cam.dist)
        assert front.all()
        np.testing.assert_allclose(back, uv, atol=1e-7)
        ref = cv2.undistortPoints(
            uv.reshape(-1, 1, 2), cam.K, cam.dist, criteria=(3, 100, 1e-14)
        ).reshape(-1, 2)
        d_cam = rays @ R  # world → camera
        np.testing.assert_allclose(d_cam[:, :2] / d_cam[:, 2:], ref, atol=1e-6)


def test_radial_only_undistortion_matches_cv2() -> None:
    rng = np.random.default_rng(7)
    K = frames.pinhole_K(640, 480, np.radians(70))
    for dist in ([-0.3, 0.1, 0, 0, -0.02], [0.15, -0.05, 0, 0, 0.0], [-0.05, 0, 0, 0, 0]):
        uv = rng.uniform([0, 0], [639, 479], (300, 2))
        ref = cv2.undistortPoints(
            uv.reshape(-1, 1, 2), K, np.array(dist), criteria=(3, 200, 1e-15)
        ).reshape(-1, 2)
        R = np.eye(3)
        rays = frames.pixel_rays(uv, R, K, dist)
        np.testing.assert_allclose(rays[:, :2] / rays[:, 2:], ref, atol=1e-7)
        back, _ = frames.project(rays * 10.0, R, np.zeros(3), K, dist)
        np.testing.assert_allclose(back, uv, atol=1e-7)


def test_conventions_yaw_pitch_roll_pan_tilt() -> None:
    # yaw from east, counter-clockwise: yaw = +90° puts the nose north.
    R = frames.rotation_world_body([0.0, 0.0, np.pi / 2])
    np.testing.assert_allclose(R @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    # pitch > 0 raises the nose.
    R = frames.rotation_world_body([0.0, 0.3, 0.0])
    assert (R @ [1, 0, 0])[2] > 0
    # roll > 0 lowers the right side (-y of FLU).
    R = frames.rotation_world_body([0.3, 0.0, 0.0])
    assert (R @ [0, -1, 0])[2] < 0
    # tilt = -90° looks straight down; the image's top (-y_cam) points forward (body x).
    R_wc, C = frames.camera_pose([0, 0, 100.0], [0, 0, 0], 0.0, -np.pi / 2)
    np.testing.assert_allclose(R_wc @ [0, 0, 1], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(R_wc @ [0, -1, 0], [1, 0, 0], atol=1e-12)
    # pan > 0 turns left: level camera panned +90° on an east-facing body looks north.
    R_wc, _ = frames.camera_pose([0, 0, 0.0], [0, 0, 0], np.pi / 2, 0.0)
    np.testing.assert_allclose(R_wc @ [0, 0, 1], [0, 1, 0], atol=1e-12)
    # image x (right) of a level, east-looking camera points south.
    R_wc, _ = frames.camera_pose([0, 0, 0.0], [0, 0, 0], 0.0, 0.0)
    np.testing.assert_allclose(R_wc @ [1, 0, 0], [0, -1, 0], atol=1e-12)


def test_attitude_round_trip_and_pan_tilt_towards() -> None:
    rng = np.random.default_rng(4)
    att = rng.uniform([-1, -1.2, -3], [1, 1.2, 3], (100, 3))
    np.testing.assert_allclose(
        frames.attitude_from_rotation(frames.rotation_world_body(att)), att, atol=1e-12
    )
    pos = np.array([10.0, -20.0, 120.0])
    target = np.array([80.0, 40.0, 3.0])
    a = np.array([0.05, -0.1, 0.7])
    pan, tilt = frames.pan_tilt_towards(pos, a, target)
    R, C = frames.camera_pose(pos, a, pan, tilt)
    K = frames.pinhole_K(640, 480, 1.0)
    uv, front = frames.project(target[None], R, C, K)
    assert front[0]
    np.testing.assert_allclose(uv[0], [K[0, 2], K[1, 2]], atol=1e-9)


def test_behind_camera_is_flagged_not_projected() -> None:
    R, C = frames.camera_pose([0, 0, 50.0], [0, 0, 0], 0.0, -np.pi / 2)
    uv, front = frames.project(np.array([[0, 0, 0.0], [0, 0, 100.0]]), R, C, np.eye(3))
    assert front.tolist() == [True, False]
    assert np.isnan(uv[1]).all() and np.isfinite(uv[0]).all()


def test_bad_input_names_the_argument() -> None:
    with pytest.raises(ValueError, match="attitude"):
        frames.rotation_world_body([1.0, 2.0])
    with pytest.raises(ValueError, match="K"):
        frames.project(np.zeros((1, 3)), np.eye(3), np.zeros(3), np.eye(2))
    with pytest.raises(ValueError, match="dist"):
        frames.project(np.zeros((1, 3)), np.eye(3), np.zeros(3), np.eye(3), [1.0, 2.0])
    with pytest.raises(ValueError, match="uv"):
        frames.pixel_rays(np.zeros((3, 3)), np.eye(3), np.eye(3))
