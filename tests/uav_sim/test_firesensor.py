from __future__ import annotations

import math

import numpy as np
import pytest

from uav_sim.firesensor import (
    FireSensorModel,
    UVSources,
    angular_gain,
    expected_radiation,
    read_sensor,
)


def _sources(pos, intensity=1000.0, lobe=np.inf, mirror=(0.0, 0.0, 0.0)):
    return UVSources(
        positions=np.atleast_2d(np.asarray(pos, float)),
        intensity=np.array([intensity]),
        flicker=np.zeros(1),
        lobe=np.array([lobe]),
        mirror=np.atleast_2d(np.asarray(mirror, float)),
        start=np.array([-np.inf]),
        names=("s",),
        is_fire=np.array([True]),
    )


M = FireSensorModel(noise_std=0.0, background=0.0)
LEVEL = np.eye(3)  # sensor axis along +E, level


def test_radiation_falls_with_distance_and_off_axis_angle():
    near = expected_radiation(M, np.zeros(3), LEVEL, _sources([10, 0, 0]), 0.0)[0]
    far = expected_radiation(M, np.zeros(3), LEVEL, _sources([20, 0, 0]), 0.0)[0]
    assert far < near / 4  # inverse square plus attenuation
    assert near == pytest.approx(1000.0 / 100 * math.exp(-10 / M.attenuation_length))
    off = expected_radiation(M, np.zeros(3), LEVEL, _sources([10, 3, 0]), 0.0)[0]
    assert 0 < off < near
    outside = expected_radiation(M, np.zeros(3), LEVEL, _sources([10, 10, 0]), 0.0)[0]
    assert outside == 0.0  # 45° off axis, beyond the 30° half aperture
    behind = expected_radiation(M, np.zeros(3), LEVEL, _sources([-10, 0, 0]), 0.0)[0]
    assert behind == 0.0


def test_gain_is_one_on_axis_and_zero_at_edges():
    assert angular_gain(np.array(0.0), np.array(0.0), 1.0, 0.5) == 1.0
    assert angular_gain(np.array(0.5), np.array(0.0), 1.0, 0.5) == 0.0
    assert angular_gain(np.array(0.0), np.array(0.25), 1.0, 0.5) == 0.0


def test_glint_only_near_mirror_direction():
    mirror = np.array([-1.0, 0.0, 0.0])  # reflected sunlight travels towards -E
    src = _sources([10, 0, 0], lobe=math.radians(10), mirror=mirror)
    seen = expected_radiation(M, np.zeros(3), LEVEL, src, 0.0)[0]
    # Same geometry but the sun reflection points elsewhere: no glint reaches the sensor.
    src2 = _sources([10, 0, 0], lobe=math.radians(10), mirror=[0.0, 0.0, 1.0])
    unseen = expected_radiation(M, np.zeros(3), LEVEL, src2, 0.0)[0]
    assert seen > 1.0 and unseen < 1e-6 * seen


def test_reading_threshold_noise_and_seed():
    m = FireSensorModel(noise_std=0.1)
    src = _sources([30, 0, 0], intensity=2000.0)  # ~2.1 units: well above threshold 1
    a = [read_sensor(m, np.zeros(3), LEVEL, src, 0.0, np.random.default_rng(4)) for _ in range(2)]
    assert a[0][0] == a[1][0] and a[0][1] is True
    quiet = [
        read_sensor(m, np.zeros(3), LEVEL, _sources([300, 0, 0]), 0.0, np.random.default_rng(i))[1]
        for i in range(50)
    ]
    assert not any(quiet)


def test_axis_world_follows_body_attitude():
    m = FireSensorModel()
    yaw, pitch, R = m.axis_world(np.array([0.0, 0.0, math.pi / 2]))  # facing north
    assert yaw == pytest.approx(math.pi / 2) and pitch == pytest.approx(m.mount_pitch)
    assert np.allclose(R[:, 0], [0.0, math.cos(m.mount_pitch), math.sin(m.mount_pitch)])


def test_bad_model_parameters():
    with pytest.raises(ValueError, match="max_range"):
        FireSensorModel(max_range=0.0)
