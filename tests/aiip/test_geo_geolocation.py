"""aiip.geolocation: eq. 1 on a hilly DEM, UT covariance against Monte Carlo, failure modes."""

from __future__ import annotations

import numpy as np
import pytest

from aiip.geolocation import (
    STATE,
    blob_base_pixel,
    geolocate_blob,
    geolocate_pixel,
    project_states,
)
from comets_core import frames
from comets_core.dem import hilly_dem
from comets_core.messages import CameraInfo, FireMeasure, Pose

DEM = hilly_dem(3000.0, 5.0, amplitude=60.0, seed=7, height_std=1.0)
EXACT_DEM = hilly_dem(3000.0, 5.0, amplitude=60.0, seed=7, height_std=0.0)
CAM = CameraInfo(
    "ir", 640, 480, frames.pinhole_K(640, 480, np.radians(50)), np.array([-0.12, 0.02, 0, 0, 0])
)
CS = np.diag(
    [1.0, 1.0, 2.0, *np.radians([1.0, 1.0, 2.0, 0.5, 0.5]) ** 2]
)  # E N U [m²], roll pitch yaw pan tilt [rad²]


def _pose(alt: float, tilt_deg: float, cov: np.ndarray = CS, yaw: float = 0.5) -> Pose:
    ground = float(DEM.height(0.0, 0.0))
    return Pose(
        0.0,
        "heliv",
        np.array([0.0, 0.0, ground + alt]),
        np.array([0.02, -0.03, yaw]),
        0.1,
        -np.radians(tilt_deg),
        cov,
    )


def test_perfect_pose_hits_the_true_ground_point_within_1cm() -> None:
    rng = np.random.default_rng(0)
    errors = []
    for _ in range(60):
        truth = np.array([*rng.uniform(-600, 600, 2), 0.0])
        truth[2] = DEM.height(truth[0], truth[1])
        pos = truth + [*rng.uniform(-250, 250, 2), rng.uniform(60, 200)]
        att = rng.uniform([-0.1, -0.1, -np.pi], [0.1, 0.1, np.pi])
        pan, tilt = frames.pan_tilt_towards(pos, att, truth)
        pan, tilt = pan + rng.normal(0, 0.1), tilt + rng.normal(0, 0.05)  # not centred
        pose = Pose(0.0, "marvin", pos, att, float(pan), float(tilt), np.zeros((8, 8)))
        R, C = frames.camera_pose(pos, att, pan, tilt, CAM)
        uv, front = frames.project(truth[None], R, C, CAM.K, CAM.dist)
        if not (front[0] and 0 <= uv[0, 0] <= 639 and 0 <= uv[0, 1] <= 479):
            continue
        # a terrain point can be hidden by a hill in front of it: then eq. 1 rightly returns
        # the hill; compare only visible points
        p, hit = geolocate_pixel(uv[0], pose, CAM, DEM)
        assert hit
        if np.linalg.norm(p - truth) > 1.0:
            continue
        errors.append(np.linalg.norm(p - truth))
        res = geolocate_blob(uv[0], np.zeros((2, 2)), pose, CAM, EXACT_DEM)
        assert res.ok
        assert np.linalg.norm(res.position - truth) < 0.01
    assert len(errors) > 30
    assert max(errors) < 0.01


@pytest.mark.parametrize(("alt", "tilt"), [(40, 30), (40, 80), (150, 30), (150, 80), (90, 55)])
def test_ut_covariance_within_10_percent_of_monte_carlo(alt: float, tilt: float) -> None:
    pose = _pose(alt, tilt)
    pixel, C_o = np.array([330.0, 250.0]), np.diag([4.0, 4.0])
    res = geolocate_blob(pixel, C_o, pose, CAM, DEM)
    assert res.ok, res.reason
    x0 = np.concatenate([pose.position, pose.attitude, [pose.pan, pose.tilt], pixel, [0.0]])
    P = np.zeros((len(STATE), len(STATE)))
    P[:8, :8], P[8:10, 8:10], P[10, 10] = CS, C_o, 1.0
    samples = np.random.default_rng(1).multivariate_normal(x0, P, 20_000)
    pts, hit = project_states(samples, CAM, DEM)
    assert hit.mean() > 0.999
    mc = np.cov(pts[hit].T)
    rel = np.linalg.norm(res.cov - mc) / np.linalg.norm(mc)
    assert rel < 0.10
    # and the UT mean within a tenth of a standard deviation of the Monte Carlo mean
    d = res.position - pts[hit].mean(axis=0)
    assert d @ np.linalg.solve(mc, d) < 0.1**2 * 3


def test_covariance_is_spd_and_a_valid_fire_measure_even_without_noise() -> None:
    pose = _pose(100, 60, cov=np.zeros((8, 8)))
    flat = hilly_dem(1000.0, 5.0, amplitude=0.0, seed=0, height_std=0.0)
    res = geolocate_blob(np.array([320.0, 240.0]), np.zeros((2, 2)), pose, CAM, flat)
    assert res.ok
    assert np.linalg.eigvalsh(res.cov).min() > 0
    FireMeasure.from_dict(
        {
            "position": res.position,
            "cov": res.cov,
            "pixel": np.array([320.0, 240.0]),
            "area_px": 3.0,
        }
    )


def test_sky_pixel_and_grazing_rays_are_rejected_with_a_reason() -> None:
    pose = _pose(100, 2, yaw=0.0)  # nearly level: the top of the image is sky
    sky = geolocate_blob(np.array([320.0, 5.0]), np.eye(2), pose, CAM, DEM)
    assert not sky.ok and "misses the terrain" in sky.reason
    assert np.isnan(sky.position).all()
    # find a pixel whose mean ray hits far away while some sigma points fly over the map edge
    found = False
    for v in np.linspace(230.0, 479.0, 60):
        res = geolocate_blob(np.array([320.0, v]), np.eye(2) * 4, pose, CAM, DEM)
        if not res.ok and "sigma points" in res.reason:
            found = True
            assert 0 < res.hits < 23 and np.isnan(res.cov).all()
            break
    assert found


def test_pixel_outside_image_and_bad_covariances_are_named() -> None:
    pose = _pose(100, 60)
    res = geolocate_blob(np.array([-5.0, 10.0]), np.eye(2), pose, CAM, DEM)
    assert not res.ok and "outside" in res.reason
    with pytest.raises(ValueError, match="C_o"):
        geolocate_blob(np.array([5.0, 10.0]), np.eye(3), pose, CAM, DEM)
    with pytest.raises(ValueError, match="pixel"):
        geolocate_blob(np.array([5.0, np.nan]), np.eye(2), pose, CAM, DEM)


def test_base_pixel_follows_the_image_of_world_down_under_roll() -> None:
    # a vertical segment of "flame" pixels, seen by a rolled camera
    pose = Pose(0.0, "m", np.array([0, 0, 100.0]), np.array([0.4, 0.0, 0.0]), 0.0, -0.6, CS)
    R, C = frames.camera_pose(pose.position, pose.attitude, pose.pan, pose.tilt, CAM)
    base = np.array([150.0, 0.0, 0.0])
    column = base + np.outer(np.linspace(0, 8, 200), [0, 0, 1.0])
    uv, _ = frames.project(column, R, C, CAM.K, CAM.dist)
    got = blob_base_pixel(uv, pose, CAM, percentile=100.0)
    assert np.linalg.norm(got - uv[0]) < 0.5  # the lowest world point, not the lowest row
    mask = np.zeros((480, 640), dtype=bool)
    mask[100:120, 200:210] = True
    b = blob_base_pixel(mask, pose, CAM)
    assert 100 <= b[1] <= 120


def test_many_blobs_at_once_equal_the_generic_unscented_transform() -> None:
    from aiip.geolocation import geolocate_blobs
    from aiip.unscented import unscented_transform

    pose = _pose(120, 50)
    pixels = np.array([[100.0, 300.0], [330.0, 250.0], [600.0, 400.0], [-3.0, 5.0]])
    C_o = np.stack([np.diag([4.0, 9.0]), np.array([[3.0, 1.0], [1.0, 2.0]]), np.eye(2), np.eye(2)])
    results = geolocate_blobs(pixels, C_o, pose, CAM, DEM)
    assert [r.ok for r in results] == [True, True, True, False]
    for px, co, res in zip(pixels[:3], C_o[:3], results[:3], strict=True):
        x0 = np.concatenate([pose.position, pose.attitude, [pose.pan, pose.tilt], px, [0.0]])
        P = np.zeros((11, 11))
        P[:8, :8], P[8:10, 8:10], P[10, 10] = CS, co, 1.0
        mean, cov = unscented_transform(lambda X: project_states(X, CAM, DEM)[0], x0, P)
        np.testing.assert_allclose(res.position, mean, atol=1e-6)
        np.testing.assert_allclose(res.cov, cov, atol=1e-6 * np.abs(cov).max())
        single = geolocate_blob(px, co, pose, CAM, DEM)
        # (batched rays may take one more refinement step: micrometre differences)
        np.testing.assert_allclose(single.cov, res.cov, atol=1e-6 * np.abs(cov).max())
