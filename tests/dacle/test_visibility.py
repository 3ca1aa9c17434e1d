"""Eq. 12's "alarm in view": in front, inside the image, in range, not hidden by terrain."""

from __future__ import annotations

import numpy as np

from comets_core.dem import DEM
from dacle.scenario import look_at_view
from dacle.visibility import alarms_in_view, in_image, terrain_clear


def test_target_on_boresight_is_seen_and_behind_is_not() -> None:
    v = look_at_view(0.0, "heliv", "ir", np.array([0.0, -80.0, 50.0]), np.zeros(3))
    pts = np.array([[0.0, 0.0, 0.0], [0.0, -160.0, 0.0], [300.0, 0.0, 0.0]])
    inside, front = in_image(v, pts)
    assert inside.tolist() == [True, False, False]
    assert front.tolist() == [True, False, True]
    # the boresight target projects on the principal point
    from comets_core.frames import project

    uv, _ = project(pts[:1], v.R_world_cam, v.position, v.camera.K)
    np.testing.assert_allclose(uv[0], v.camera.K[:2, 2], atol=1e-9)


def test_out_of_range() -> None:
    v = look_at_view(0.0, "heliv", "ir", np.array([0.0, -80.0, 50.0]), np.zeros(3), max_range=50.0)
    assert not alarms_in_view(v, np.zeros((1, 3)))[0]


def test_terrain_occlusion_by_a_ridge() -> None:
    n = 41
    h = np.zeros((n, n))
    h[:, 18:20] = 80.0  # a north-south ridge at E = 90..95 m (resolution 5 m)
    dem = DEM(h, (0.0, 0.0), 5.0)
    cam = np.array([20.0, 100.0, 40.0])
    behind = np.array([[160.0, 100.0, 0.0]])
    before = np.array([[60.0, 100.0, 0.0]])
    assert not terrain_clear(dem, cam, behind)[0]
    assert terrain_clear(dem, cam, before)[0]
    v = look_at_view(0.0, "heliv", "ir", cam, behind[0])
    assert in_image(v, behind)[0][0]  # it projects inside the image...
    assert not alarms_in_view(v, behind, dem)[0]  # ...but the ridge hides it
    assert alarms_in_view(v, behind)[0]  # without a DEM no occlusion test


def test_alarm_on_a_slope_is_not_hidden_by_its_own_ground() -> None:
    n = 41
    E, _ = np.meshgrid(np.arange(n) * 5.0, np.arange(n) * 5.0)
    dem = DEM(0.3 * E, (0.0, 0.0), 5.0)  # rising eastwards
    alarm = np.array([[100.0, 100.0, 30.0]])
    assert terrain_clear(dem, np.array([20.0, 100.0, 60.0]), alarm)[0]
