"""Renderer geometry cross-checked independently: cv2.projectPoints and comets_core.dem."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from comets_core.dem import intersect_rays
from comets_core.frames import camera_pose, pan_tilt_towards, pinhole_K, rvec_tvec
from comets_core.messages import CameraInfo
from uav_sim.appearance import COVER_SKY
from uav_sim.render import FireGeom, Renderer, camera_rays, encode_jpeg, place_fires
from uav_sim.terrain import scenario_dem

CAM = CameraInfo(
    kind="visual",
    width=320,
    height=240,
    K=pinhole_K(320, 240, math.radians(45.0)),
    dist=np.array([-0.08, 0.01, 0.001, -0.0005, 0.0]),
)


def _random_views(centre, n, rng, dist_range=(35.0, 90.0)):
    """Camera poses around ``centre`` looking near it (target jittered so it is off-centre)."""
    for _ in range(n):
        d = rng.uniform(*dist_range)
        az = rng.uniform(-np.pi, np.pi)
        elev = rng.uniform(math.radians(25), math.radians(70))
        pos = centre + d * np.array(
            [math.cos(az) * math.cos(elev), math.sin(az) * math.cos(elev), math.sin(elev)]
        )
        att = np.array([rng.normal(0, 0.05), rng.normal(0, 0.05), rng.uniform(-np.pi, np.pi)])
        aim = centre + rng.normal(0, 0.12 * d, 3) * np.array([1, 1, 0.3])
        pan, tilt = pan_tilt_towards(pos, att, aim)
        yield camera_pose(pos, att, float(pan), float(tilt), CAM)


def test_camera_rays_match_cv2_projection():
    rays = camera_rays(CAM)
    pts = rays.reshape(-1, 3)[::97] * 10.0
    uv, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), CAM.K, CAM.dist)
    h, w = CAM.height, CAM.width
    vv, uu = np.divmod(np.arange(h * w)[::97], w)
    assert np.max(np.abs(uv.reshape(-1, 2) - np.c_[uu, vv])) < 1e-3


def test_fire_centroid_matches_cv2_project_points(small_scenario, small_terrain):
    """Acceptance: rendered fire centroids within 1 px of cv2.projectPoints of the fire."""
    # A 1 m base disc without flames: its centroid is the projection of its centre up to the
    # perspective bias (~ f·(r/d)², a few tenths of a pixel here) and pixel quantization.
    base = place_fires(small_scenario.fires, small_terrain.heights.sample)[0]
    fires = (FireGeom(base.centre, 1.0, 0.0, 0.0, 0.0),)
    r = Renderer(small_terrain, fires, CAM)
    rng = np.random.default_rng(3)
    errors = []
    for R, C in _random_views(fires[0].centre, 30, rng, (40.0, 90.0)):
        layers = r.layers(R, C, 0.0, rng)
        ys, xs = np.nonzero(layers.fire_mask)
        if ys.size < 8:
            continue
        rvec, tvec = rvec_tvec(R, C)
        uv, _ = cv2.projectPoints(fires[0].centre[None], rvec, tvec, CAM.K, CAM.dist)
        u, v = uv.ravel()
        if not (5 < u < CAM.width - 5 and 5 < v < CAM.height - 5):
            continue
        errors.append(math.hypot(xs.mean() - u, ys.mean() - v))
    assert len(errors) >= 20
    assert max(errors) < 1.0, errors
    assert np.mean(errors) < 0.4


def test_ground_points_lie_on_dem_and_agree_with_intersect_rays(small_scenario, small_terrain):
    fires = place_fires(small_scenario.fires, small_terrain.heights.sample)
    r = Renderer(small_terrain, fires, CAM)
    dem = scenario_dem(small_scenario, small_terrain)
    rng = np.random.default_rng(5)
    for R, C in _random_views(fires[0].centre, 6, rng, (40.0, 120.0)):
        g = r.ground_points(R, C)
        hit = np.isfinite(g[..., 0])
        assert hit.mean() > 0.95
        pts = g[hit][::53].astype(np.float64)
        assert np.max(np.abs(pts[:, 2] - dem.height(pts[:, 0], pts[:, 1]))) < 0.06
        # Same pixels through the geometry helper's independent ray caster.
        rays = (r.rays_cam[hit][::53]) @ R.T
        hits = intersect_rays(dem, np.broadcast_to(C, rays.shape), rays)
        ok = hits.hit
        assert ok.mean() > 0.99
        assert np.percentile(np.linalg.norm(hits.points[ok] - pts[ok], axis=1), 99) < 0.3
        # And each ground point projects back onto its own pixel.
        rvec, tvec = rvec_tvec(R, C)
        uv, _ = cv2.projectPoints(pts, rvec, tvec, CAM.K, CAM.dist)
        ys, xs = np.nonzero(hit)
        assert np.max(np.abs(uv.reshape(-1, 2) - np.c_[xs[::53], ys[::53]])) < 0.02


def test_flames_have_height_and_are_hidden_without_fire(small_scenario, small_terrain):
    base = place_fires(small_scenario.fires, small_terrain.heights.sample)[0]
    tall = FireGeom(base.centre, base.radius, 4.0, 0.0, 0.0)
    flat = FireGeom(base.centre, base.radius, 0.0, 0.0, 0.0)
    # A side view from 40 m at 20° elevation, looking at the fire base.
    pos = base.centre + 40.0 * np.array([math.cos(0.4), math.sin(0.4), 0.0]) + [0, 0, 14.6]
    att = np.array([0.0, 0.0, 0.4 + math.pi])
    pan, tilt = pan_tilt_towards(pos, att, base.centre)
    R, C = camera_pose(pos, att, float(pan), float(tilt), CAM)
    rng = np.random.default_rng(0)
    m_tall = Renderer(small_terrain, (tall,), CAM).layers(R, C, 0.0, rng).fire_mask
    m_flat = Renderer(small_terrain, (flat,), CAM).layers(R, C, 0.0, rng).fire_mask
    assert m_flat.sum() > 10 and m_tall.sum() > 2 * m_flat.sum()
    top_tall = np.nonzero(m_tall.any(axis=1))[0].min()
    top_flat = np.nonzero(m_flat.any(axis=1))[0].min()
    # 4 m of flame at ~40 m and f ≈ 386 px: roughly 35 px taller (minus the tilt of the view).
    assert top_flat - top_tall > 20
    # A fire that has not started is not drawn.
    later = FireGeom(base.centre, base.radius, 4.0, 0.0, 100.0)
    assert not Renderer(small_terrain, (later,), CAM).layers(R, C, 0.0, rng).fire_mask.any()


def test_sky_above_horizon_and_layer_types(small_scenario, small_terrain):
    fires = place_fires(small_scenario.fires, small_terrain.heights.sample)
    r = Renderer(small_terrain, fires, CAM)
    pos = np.array([0.0, 0.0, 200.0])
    R, C = camera_pose(pos, np.zeros(3), 0.0, math.radians(-5.0), CAM)
    rng = np.random.default_rng(1)
    layers = r.layers(R, C, 0.0, rng)
    assert (layers.cover[0] == COVER_SKY).all()  # top row: sky
    assert (layers.cover[-1] != COVER_SKY).all()  # bottom row: terrain
    assert layers.texture.dtype == np.float32 and 0 <= layers.texture.min()
    img = r.render(R, C, 0.0, rng).image
    assert img.shape == (240, 320, 3) and img.dtype == np.uint8
    jpeg = encode_jpeg(img, 75)
    assert jpeg[:2] == b"\xff\xd8"
    back = cv2.cvtColor(cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR), 4)
    assert np.abs(back.astype(int) - img).mean() < 8  # RGB order preserved through BGR I/O


def test_ir_camera_sees_fire_saturated(small_scenario, small_terrain):
    fires = place_fires(small_scenario.fires, small_terrain.heights.sample)
    ir = CameraInfo(kind="ir", width=320, height=240, K=CAM.K, dist=np.zeros(5))
    r = Renderer(small_terrain, fires, ir)
    pos = fires[0].centre + np.array([-30.0, -30.0, 30.0])
    att = np.array([0.0, 0.0, math.pi / 4])
    pan, tilt = pan_tilt_towards(pos, att, fires[0].centre)
    R, C = camera_pose(pos, att, float(pan), float(tilt), ir)
    out = r.render(R, C, 0.0, np.random.default_rng(2))
    assert out.image.ndim == 2
    assert out.image[out.fire_mask].mean() > 200 > out.image[~out.fire_mask].mean()


def test_bad_arguments():
    with pytest.raises(ValueError, match="quality"):
        encode_jpeg(np.zeros((4, 4), np.uint8), 0)


def test_flame_tip_projects_where_cv2_puts_the_apex(small_scenario, small_terrain):
    base = place_fires(small_scenario.fires, small_terrain.heights.sample)[0]
    tall = FireGeom(base.centre, 1.5, 4.0, 0.0, 0.0)
    r = Renderer(small_terrain, (tall,), CAM)
    rng = np.random.default_rng(0)
    apex = base.centre + [0.0, 0.0, 4.0]
    for az in np.linspace(0, 2 * np.pi, 5, endpoint=False):
        for d, el in ((30.0, 0.3), (50.0, 0.5), (40.0, 0.15)):
            pos = base.centre + d * np.array(
                [math.cos(az) * math.cos(el), math.sin(az) * math.cos(el), math.sin(el)]
            )
            att = np.array([0.0, 0.0, az + math.pi])
            pan, tilt = pan_tilt_towards(pos, att, base.centre + [0.0, 0.0, 2.0])
            R, C = camera_pose(pos, att, float(pan), float(tilt), CAM)
            ys, _ = np.nonzero(r.layers(R, C, 0.0, rng).fire_mask)
            rvec, tvec = rvec_tvec(R, C)
            uv, _ = cv2.projectPoints(apex[None], rvec, tvec, CAM.K, CAM.dist)
            # The topmost pixel whose centre ray meets the cone lies just below the apex.
            assert 0.0 <= ys.min() - uv.ravel()[1] < 1.5
