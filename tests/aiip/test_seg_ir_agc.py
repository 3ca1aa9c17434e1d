"""8-bit frames of thermal cameras with automatic gain: levels relative to each frame (#14).

No real thermal frames with fire and labels exist in the shared data (its one thermal video
has no fire), so these checks run on the simulator's AGC thermal camera (uav_sim.thermal),
whose gain and offset span the whole 8-bit range.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from aiip.baselines import baseline_detectors
from aiip.characterize import characterize
from aiip.detector import FireDetector, load_model
from aiip.ir_relative import RelativeRule, frame_z
from aiip.ir_threshold import IRThresholdModel, train_ir_threshold
from deploy.cli import main
from uav_sim.appearance import JPEG_QUALITY_FLOOR, SceneLayers
from uav_sim.imagesets import make_set
from uav_sim.thermal import agc_frame, ir_radiance, render_agc_ir


def _gain_offset(img: np.ndarray, gain: float, offset: float) -> np.ndarray:
    return np.clip(np.round(gain * img.astype(np.float64) + offset), 0, 255).astype(np.uint8)


def test_levels_and_masks_do_not_move_with_gain_and_offset() -> None:
    # without fire the AGC spreads the terrain over many levels: z is the same after half
    # the gain and a higher offset (no clipping), up to rounding
    quiet, _ = make_set(6, "ir", seed=5, jpeg_quality=None, agc=True, fire_prob=0.0)
    for img in quiet:
        low = (img // 2 + 100).astype(np.uint8)
        z = frame_z(img)
        assert np.percentile(np.abs(frame_z(low) - z), 99) < 0.1 * (z.max() - z.min())
    # with fire the terrain sits in a few levels (the scale's floor of 1 level): z of the fire
    # halves with the gain, and stays far above the confirmation level
    images, masks = make_set(8, "ir", seed=5, jpeg_quality=None, agc=True, fire_prob=1.0)
    det = FireDetector.load("ir-agc")
    for img, m in zip(images, masks, strict=True):
        low = (img // 2 + 100).astype(np.uint8)
        a, b = det.mask(img), det.mask(low)
        assert (a & m).any() and (b & m).any()
        assert (a & b).sum() >= 0.7 * a.sum()


def test_the_agc_camera_spans_the_8_bit_range() -> None:
    images, masks = make_set(60, "ir", seed=3, jpeg_quality=None, agc=True, fire_prob=0.7)
    tops = np.array([i.max() for i in images])
    floors = np.array([i.min() for i in images])
    assert tops.min() < 150 and (tops == 255).mean() > 0.1 and floors.max() > 100
    # with fire in view, the terrain sits far under it: the fire is tens of robust units up
    fire = [frame_z(i)[m].max() for i, m in zip(images, masks, strict=True) if m.any()]
    assert np.median(fire) > 20


def test_a_fire_far_below_grey_242_is_still_found() -> None:
    layers = SceneLayers.blank(120, 160)
    layers.fire[60:66, 80:86] = 0.8
    rng = np.random.default_rng(4)
    det = FireDetector.load("ir-agc")
    found = 0
    for _ in range(20):
        frame = agc_frame(ir_radiance(layers, rng), rng)
        dim = _gain_offset(frame, 0.4, 10.0)  # a camera whose fire tops out under 120
        assert dim.max() < 120
        found += bool(det.mask(dim)[60:66, 80:86].any()) and not det.mask(dim)[:50].any()
    assert found == 20
    # the fixed-gain (intensity) model needs the sensor's saturation: it misses this fire
    assert not FireDetector.load("ir").mask(dim).any()


def test_agc_frames_fire_seen_in_nine_of_ten_with_fewer_false_blobs_than_the_baselines() -> None:
    images, masks = make_set(
        150, "ir", seed=909, jpeg_quality=JPEG_QUALITY_FLOOR, agc=True, fire_prob=0.6
    )
    det = FireDetector.load("ir-agc")
    ours = characterize(images, masks, det.mask, sensor="ir")
    assert ours.fire_images > 60
    assert ours.fire_images_detected >= 0.9 * ours.fire_images
    for name, fn in baseline_detectors("ir", det.model.correction, det.model.min_area).items():
        base = characterize(images, masks, fn, sensor="ir")
        assert ours.false_blobs < 0.2 * base.false_blobs, name


def test_training_chooses_levels_and_the_model_round_trips(tmp_path: Path) -> None:
    images, masks = make_set(80, "ir", seed=12, jpeg_quality=(40, 70), agc=True)
    model = train_ir_threshold(images, masks, response="agc", pf_target=0.05)
    assert model.response == "agc" and model.anfis is None
    rule = model.relative
    assert 1.0 <= rule.z_segment <= rule.z_core
    assert model.meta["val_object_pd"] > 0.9 and model.meta["val_object_pf"] <= 0.05
    model.save(tmp_path / "agc.npz")
    again = load_model(tmp_path / "agc.npz")
    assert again.response == "agc" and again.relative == rule
    for img in images[:5]:
        np.testing.assert_array_equal(FireDetector(again).mask(img), FireDetector(model).mask(img))
    # the mission's model has no "response" field in its file: it is the fixed-gain camera's
    assert load_model("ir").response == "intensity"


def test_wrong_settings_are_clear_errors() -> None:
    with pytest.raises(ValueError, match="z_core"):
        RelativeRule(z_segment=10.0, z_core=5.0)
    with pytest.raises(ValueError, match="finite"):
        RelativeRule(z_segment=float("nan"))
    with pytest.raises(ValueError, match="response"):
        replace(load_model("ir"), response="thermal")
    with pytest.raises(ValueError, match="ANFIS"):
        IRThresholdModel(anfis=None)
    with pytest.raises(ValueError, match="no grey-level threshold"):
        load_model("ir-agc").threshold(np.zeros((8, 8), np.uint8))
    with pytest.raises(ValueError, match="no fire"):
        blank = [np.zeros((16, 16), np.uint8)] * 4
        train_ir_threshold(blank, [np.zeros((16, 16), bool)] * 4, response="agc")


def test_agc_frames_of_an_unmoving_scene_are_all_zero_z() -> None:
    flat = np.full((32, 32), 77, np.uint8)
    assert not frame_z(flat).any() and not FireDetector.load("ir-agc").mask(flat).any()
    assert render_agc_ir(SceneLayers.blank(24, 32), np.random.default_rng(0)).dtype == np.uint8


def test_comets_train_response_agc(tmp_path: Path, capsys) -> None:
    out = tmp_path / "agc.npz"
    argv = ["train", "--sensor", "ir", "--response", "agc", "--sim", "40", "--out", str(out)]
    assert main([*argv, "--jpeg-quality", "60", "--no-characterize"]) == 0
    model = load_model(out)
    assert model.response == "agc" and model.meta["response"] == "agc"
    assert "AGC camera" in model.meta["simulated"]["generator"]
    capsys.readouterr()
    bad = ["train", "--sensor", "visual", "--response", "agc", "--out", str(tmp_path / "v.npz")]
    assert main(bad) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--response" in err[0]
    assert main(["characterize", "--sensor", "ir", "--model", "ir-agc", "--store"]) == 2
