"""IR segmentation relative to each frame (8-bit AGC) and physical (radiometric) (issue #14)."""

from __future__ import annotations

import numpy as np
import pytest

from aiip.baselines import baseline_detectors
from aiip.characterize import characterize
from aiip.detector import FireDetector, load_model
from aiip.ir_threshold import frame_stats, histogram_features
from aiip.radiometric import RadiometricRule
from uav_sim.appearance import JPEG_QUALITY_FLOOR
from uav_sim.imagesets import agc_jitter, make_set


def _gain_offset(img: np.ndarray, gain: float, offset: float) -> np.ndarray:
    return np.clip(np.round(gain * img.astype(np.float64) + offset), 0, 255).astype(np.uint8)


def test_features_and_levels_do_not_move_with_gain_and_offset() -> None:
    images, _ = make_set(6, "ir", seed=5, jpeg_quality=None, fire_prob=1.0)
    for img in images:
        # halve the range and lift it: no clipping, so the frame's own units are unchanged
        other = _gain_offset(img, 0.5, 100.0)
        np.testing.assert_allclose(histogram_features(img), histogram_features(other), atol=0.06)
        a, b = frame_stats(img), frame_stats(other)
        assert b.median == pytest.approx(0.5 * a.median + 100, abs=1.0)


def test_fire_far_below_grey_242_is_still_confirmed() -> None:
    # the old rule needed 3 pixels >= 242: with a low AGC gain this fire never reaches 150
    det = FireDetector.load("ir")
    images, masks = make_set(20, "ir", seed=8, jpeg_quality=None, fire_prob=1.0)
    found = 0
    for img, m in zip(images, masks, strict=True):
        low = _gain_offset(img, 0.55, 5.0)
        assert low.max() < 150
        found += bool((det.mask(low) & m).any())
    assert found >= 0.8 * len(images)


def test_agc_varied_frames_fewer_false_blobs_than_otsu_and_hottest_share() -> None:
    images, masks = make_set(
        120, "ir", seed=909, jpeg_quality=JPEG_QUALITY_FLOOR, agc=True, fire_prob=0.6
    )
    assert min(i.max() for i in images) < 140 and max(i.min() for i in images) > 100
    det = FireDetector.load("ir")
    ours = characterize(images, masks, det.mask, sensor="ir")
    for name, fn in baseline_detectors("ir", det.model.correction, det.model.min_area).items():
        base = characterize(images, masks, fn, sensor="ir")
        assert ours.false_blobs < 0.2 * base.false_blobs, name
    # measured 0.34 here (0.40 on the 300-frame set of docs/segmentation.md): short of the
    # issue's 90 %, see the docs; this guards the level reached, not the goal
    assert ours.pd > 0.25


def test_radiometric_frames_use_physical_thresholds() -> None:
    rng = np.random.default_rng(3)
    celsius = 20.0 + 8.0 * rng.random((120, 160))
    celsius[20:40, 20:50] = 70.0 + 5 * rng.random((20, 30))  # a sun-heated roof
    celsius[80:88, 100:110] = 300.0  # a fire (0.01 K per count in 16 bits tops out at 382 °C)
    det = FireDetector.load("ir")
    counts = np.round((celsius + 273.15) / 0.01).astype(np.uint16)  # T-linear 0.01 K/count
    for frame in (counts, celsius.astype(np.float32)):
        m = det.mask(frame)
        assert m[80:88, 100:110].all() and not m[20:40, 20:50].any()
    kelvin = FireDetector(load_model("ir"))
    kelvin.model.radiometric = RadiometricRule(float_unit="kelvin")
    assert kelvin.mask((celsius + 273.15).astype(np.float32))[84, 105]
    with pytest.raises(ValueError, match="float_unit"):
        RadiometricRule(float_unit="fahrenheit")


def test_agc_jitter_spans_the_8_bit_range() -> None:
    images, _ = make_set(1, "ir", seed=1, jpeg_quality=None)
    rng = np.random.default_rng(0)
    outs = [agc_jitter(images[0], rng) for _ in range(200)]
    assert min(o.min() for o in outs) < 10 and max(o.min() for o in outs) > 120
    assert min(o.max() for o in outs) < 150 and max(o.max() for o in outs) == 255
