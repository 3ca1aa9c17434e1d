"""Radiometric IR frames (16-bit counts, float temperatures) take physical thresholds."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from aiip.detector import FireDetector, load_model
from aiip.radiometric import RadiometricRule


def _scene() -> np.ndarray:
    rng = np.random.default_rng(3)
    celsius = 20.0 + 8.0 * rng.random((120, 160))
    celsius[20:40, 20:50] = 70.0 + 5 * rng.random((20, 30))  # a sun-heated roof
    celsius[80:88, 100:110] = 300.0  # a fire (0.01 K per count in 16 bits tops out at 382 °C)
    return celsius


def test_radiometric_frames_use_physical_thresholds() -> None:
    celsius = _scene()
    det = FireDetector.load("ir")
    counts = np.round((celsius + 273.15) / 0.01).astype(np.uint16)  # T-linear 0.01 K/count
    for frame in (counts, celsius.astype(np.float32)):
        m = det.mask(frame)
        assert m[80:88, 100:110].all() and not m[20:40, 20:50].any()
        assert not m[:, :90].any()  # nothing else in the frame is hot
    kelvin = FireDetector(
        replace(load_model("ir"), radiometric=RadiometricRule(float_unit="kelvin"))
    )
    assert kelvin.mask((celsius + 273.15).astype(np.float32))[84, 105]
    # read as Celsius, the same kelvin frame is all "hot": the unit matters
    assert det.model.radiometric.segment_core((celsius + 273.15).astype(np.float32))[0].all()


def test_a_fire_below_the_core_temperature_is_not_confirmed() -> None:
    celsius = _scene()
    celsius[80:88, 100:110] = 120.0  # above segment_c (90) but below core_c (140)
    assert not FireDetector.load("ir").mask(celsius.astype(np.float32)).any()


def test_rule_checks_and_round_trip(tmp_path) -> None:
    with pytest.raises(ValueError, match="float_unit"):
        RadiometricRule(float_unit="fahrenheit")
    with pytest.raises(ValueError, match="core_c"):
        RadiometricRule(segment_c=150.0, core_c=100.0)
    with pytest.raises(ValueError, match="uint16 or float"):
        RadiometricRule().celsius(np.zeros((4, 4), np.int32))
    rule = RadiometricRule(kelvin_per_count=0.04, offset_k=1.0, float_unit="kelvin")
    model = replace(load_model("ir"), radiometric=rule)
    model.save(tmp_path / "m.npz")
    assert load_model(tmp_path / "m.npz").radiometric == rule
    # 8-bit frames are unchanged by the radiometric settings
    img = np.full((40, 40), 30, np.uint8)
    img[10:20, 10:20] = 255
    np.testing.assert_array_equal(FireDetector(model).mask(img), FireDetector.load("ir").mask(img))
