"""Flames have height: geolocating the blob's base instead of its centroid removes the bias."""

from __future__ import annotations

import numpy as np

from aiip.geolocation import blob_base_pixel, geolocate_pixel
from comets_core import frames
from comets_core.dem import hilly_dem
from comets_core.messages import CameraInfo, Pose

CAM = CameraInfo("visual", 640, 480, frames.pinhole_K(640, 480, np.radians(40)), np.zeros(5))


def flame_mask(base: np.ndarray, radius: float, height: float, R, C, rng) -> np.ndarray:
    """Rasterize a solid cone of flame (base disc on the ground, apex ``height`` above)."""
    n = 60_000
    z = height * (1 - np.sqrt(rng.uniform(0, 1, n)))  # more volume near the base
    r = radius * (1 - z / height) * np.sqrt(rng.uniform(0, 1, n))
    a = rng.uniform(0, 2 * np.pi, n)
    pts = base + np.column_stack([r * np.cos(a), r * np.sin(a), z])
    uv, front = frames.project(pts, R, C, CAM.K, CAM.dist)
    uv = np.rint(uv[front]).astype(int)
    ok = (uv[:, 0] >= 0) & (uv[:, 0] < 640) & (uv[:, 1] >= 0) & (uv[:, 1] < 480)
    mask = np.zeros((480, 640), dtype=bool)
    mask[uv[ok, 1], uv[ok, 0]] = True
    return mask


def test_base_pixel_removes_most_of_the_flame_height_bias() -> None:
    dem = hilly_dem(2000.0, 5.0, amplitude=20.0, seed=4)
    rng = np.random.default_rng(0)
    bias_centroid, bias_base = [], []
    for _ in range(12):
        base = np.array([*rng.uniform(-200, 200, 2), 0.0])
        base[2] = dem.height(base[0], base[1])
        az = rng.uniform(-np.pi, np.pi)
        dist, alt = rng.uniform(150, 300), rng.uniform(60, 120)
        pos = base + [dist * np.cos(az), dist * np.sin(az), alt]
        att = np.array([0.0, 0.0, az + np.pi])
        pan, tilt = frames.pan_tilt_towards(pos, att, base + [0, 0, 2.0])
        pose = Pose(0.0, "h", pos, att, float(pan), float(tilt), np.eye(8) * 1e-6)
        R, C = frames.camera_pose(pos, att, pan, tilt, CAM)
        mask = flame_mask(base, 1.5, 6.0, R, C, rng)
        v, u = np.nonzero(mask)
        centroid = np.array([u.mean(), v.mean()])
        p_c, hit_c = geolocate_pixel(centroid, pose, CAM, dem)
        p_b, hit_b = geolocate_pixel(blob_base_pixel(mask, pose, CAM), pose, CAM, dem)
        assert hit_c and hit_b
        away = (base - pos)[:2] / np.linalg.norm((base - pos)[:2])  # from camera to fire
        bias_centroid.append((p_c - base)[:2] @ away)
        bias_base.append((p_b - base)[:2] @ away)
    bias_centroid, bias_base = np.array(bias_centroid), np.array(bias_base)
    # the centroid puts the fire behind its base, by metres
    assert np.median(bias_centroid) > 2.0
    # the base pixel (near rim moved up by the base ellipse's half-height) lands on the base
    assert np.max(np.abs(bias_base)) < 1.0
    assert np.median(np.abs(bias_base)) < 0.15 * np.median(bias_centroid)


def test_near_rim_without_centring_is_one_radius_in_front() -> None:
    dem = hilly_dem(1000.0, 5.0, amplitude=0.0, seed=0)
    base = np.array([0.0, 0.0, 0.0])
    pos = np.array([-200.0, 0.0, 100.0])
    att = np.array([0.0, 0.0, 0.0])
    pan, tilt = frames.pan_tilt_towards(pos, att, base + [0, 0, 2.0])
    pose = Pose(0.0, "h", pos, att, float(pan), float(tilt), np.eye(8) * 1e-6)
    R, C = frames.camera_pose(pos, att, pan, tilt, CAM)
    mask = flame_mask(base, 2.0, 6.0, R, C, np.random.default_rng(1))
    rim, _ = geolocate_pixel(blob_base_pixel(mask, pose, CAM, centre=False), pose, CAM, dem)
    ctr, _ = geolocate_pixel(blob_base_pixel(mask, pose, CAM), pose, CAM, dem)
    assert -2.3 < rim[0] < -1.0  # near the rim, about one radius towards the camera
    assert abs(ctr[0]) < 0.5
