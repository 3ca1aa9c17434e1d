"""IR segmentation on 8-bit AGC frames: uav_sim.agc, aiip.ir_relative, the relative IR model."""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
import pytest

from aiip.baselines import baseline_detectors
from aiip.characterize import characterize
from aiip.detector import FireDetector
from aiip.ir_levels import confirm_relative
from aiip.ir_relative import background_stats, frame_stats, relative_features
from aiip.ir_threshold import IRThresholdModel, train_ir_threshold
from benchmarks.bench_ir_agc import agc_counts, agc_frames
from uav_sim.agc import AgcRange, apply_agc, sensor_signal
from uav_sim.appearance import render_ir
from uav_sim.imagesets import make_set, random_scene


def test_agc_spans_the_8bit_range_and_stretches_fire_free_frames() -> None:
    rng = np.random.default_rng(3)
    medians, tops = [], []
    for _ in range(60):
        scene = random_scene(rng, fire_prob=0.0, distractor_prob=1.0)
        out = apply_agc(sensor_signal(scene, render_ir(scene, rng)), rng)
        medians.append(np.median(out))
        tops.append(int(out.max()))
    assert min(medians) < 60 and max(medians) > 200  # dark and wholly bright frames
    assert np.mean(np.array(tops) == 255) > 0.25  # the warmest benign object stretched to 255
    assert min(tops) < 200  # and frames that never reach 240
    with pytest.raises(ValueError, match="finite non-empty HxW"):
        apply_agc(np.zeros((3, 3, 3)), rng)
    always = AgcRange(stretch=1.0, gamma=None)
    assert int(apply_agc(np.arange(64.0).reshape(8, 8), rng, always).max()) == 255


def test_sensor_signal_puts_fire_above_the_8bit_clip() -> None:
    rng = np.random.default_rng(4)
    scene = random_scene(rng, fire_prob=1.0)
    img = render_ir(scene, rng)
    s = sensor_signal(scene, img)
    assert s[scene.fire_mask].max() > 400 and np.array_equal(
        s[~scene.fire_mask], img[~scene.fire_mask]
    )


def test_relative_features_and_z_do_not_move_with_gain_and_offset() -> None:
    images, _ = make_set(20, "ir", seed=5, jpeg_quality=None, fire_prob=1.0)
    for img in images:
        agc = np.clip(np.rint(0.6 * img.astype(np.float64) + 90), 0, 255).astype(np.uint8)
        a, b = frame_stats(img), frame_stats(agc)
        # median and MAD are whole grey levels: a MAD of 5-8 levels quantizes by up to ~20 %
        assert (b.top - b.median) / b.scale == pytest.approx((a.top - a.median) / a.scale, rel=0.3)
        np.testing.assert_allclose(relative_features(img), relative_features(agc), atol=0.06)


@pytest.fixture(scope="module")
def agc_sets() -> tuple:
    return agc_frames(120, seed=4242), agc_frames(120, seed=4243, fire_prob=0.0)


def test_shipped_relative_model_detects_fire_on_agc_frames_absolute_rule_does_not(
    agc_sets: tuple,
) -> None:
    (fire_imgs, fire_masks), (free_imgs, free_masks) = agc_sets
    shipped = FireDetector.load("ir")
    assert shipped.model.mode == "relative"
    ours = agc_counts(fire_imgs, fire_masks, shipped.mask)
    ours_free = agc_counts(free_imgs, free_masks, shipped.mask)
    assert ours.detection_rate >= 0.9
    # the previous rule: an absolute grey level (3 pixels >= a level) trained on fixed-gain frames
    t_images, t_masks = make_set(300, "ir", seed=1, jpeg_quality=[40, 60, 80])
    fixed = FireDetector(train_ir_threshold(t_images, t_masks, mode="absolute", seed=0))
    old = agc_counts(fire_imgs, fire_masks, fixed.mask)
    old_free = agc_counts(free_imgs, free_masks, fixed.mask)
    assert old.detection_rate < 0.85
    # fire-free AGC frames: a roof the AGC clipped to 255 is the same pixels as a clipped fire,
    # so some remain (32 of 120 frames against the absolute rule's 64 when written)
    assert ours_free.false_frames < 0.6 * old_free.false_frames
    # far fewer false blobs than the two untrained baselines on the same frames
    m = shipped.model
    for name, base in baseline_detectors("ir", m.correction, m.min_area).items():
        b, b_free = agc_counts(fire_imgs, fire_masks, base), agc_counts(free_imgs, free_masks, base)
        assert ours.false_blobs + ours_free.false_blobs < 0.2 * (
            b.false_blobs + b_free.false_blobs
        ), name


def test_relative_model_round_trip_and_old_files_load_as_absolute(tmp_path) -> None:
    images, masks = make_set(60, "ir", seed=6, agc="signal")
    model = train_ir_threshold(images, masks, epochs=30, seed=0)
    path = tmp_path / "rel.npz"
    model.save(path)
    again = IRThresholdModel.load(path)
    assert (again.mode, again.core_z, again.plateau_bonus) == (
        model.mode,
        model.core_z,
        model.plateau_bonus,
    )
    for img in images[:5]:
        assert again.threshold(img) == pytest.approx(model.threshold(img))
    arrays = dict(np.load(path))
    del arrays["mode"], arrays["relative"]
    old = tmp_path / "old.npz"
    np.savez(old, **arrays)
    assert IRThresholdModel.load(old).mode == "absolute"
    with pytest.raises(ValueError, match="mode: expected one of"):
        train_ir_threshold(images, masks, mode="agc")


def test_bright_frame_threshold_stays_under_its_maximum() -> None:
    # the failure: a whole bright AGC frame, the fire a little above it
    rng = np.random.default_rng(7)
    img = np.clip(rng.normal(215, 3, (120, 160)), 0, 255).astype(np.uint8)
    img[50:58, 70:80] = 238
    model = FireDetector.load("ir").model
    assert model.threshold(img) < img.max()
    assert FireDetector(model).mask(img)[50:58, 70:80].mean() > 0.5


def test_background_leaves_out_a_large_fire_and_its_blurred_edge() -> None:
    # the failure of a whole-frame scale: a fire on a fifth of a frame of dark water and fields
    rng = np.random.default_rng(8)
    img = rng.normal(100, 4, (120, 160))
    img[:40] = rng.normal(25, 2, (40, 160))
    fire = np.zeros((120, 160), np.float32)
    fire[50:110, 20:80] = 1.0
    img = np.maximum(img, 255.0 * cv2.GaussianBlur(fire, (0, 0), 1.0))
    img = np.clip(img, 0, 255).astype(np.uint8)
    t = 250
    whole = frame_stats(img)
    below = background_stats(img, t)  # the fire's edge under the threshold is its upper tail
    ring = background_stats(img, t, segmented=img > t)
    assert (whole.top - whole.median) / whole.scale < 3
    assert (255 - below.median) / below.scale < 3
    assert (255 - ring.median) / ring.scale > 20 and ring.scale < 12
    model = FireDetector.load("ir").model
    assert FireDetector(model).mask(img)[60:100, 30:70].all()


def test_level_choice_matches_the_detector_and_keeps_a_pf_target() -> None:
    model = FireDetector.load("ir").model
    f_images, f_masks = make_set(60, "ir", seed=9, jpeg_quality=40)
    a_images, a_masks = make_set(60, "ir", seed=10, jpeg_quality=40, agc="signal")
    images, masks = f_images + a_images, f_masks + a_masks
    groups = ["fixed"] * 60 + ["agc"] * 60
    chosen, info = confirm_relative(model, images, masks, groups)
    assert set(info["val_rates"]) == {"fixed", "agc"}
    # the vectorized rates are what the detector does with those levels, frame for frame
    for g, imgs, ms in (("fixed", f_images, f_masks), ("agc", a_images, a_masks)):
        c = characterize(imgs, ms, FireDetector(chosen).mask, sensor="ir")
        pd, pf = info["val_rates"][g]
        assert round(pf * len(imgs)) == c.false_images
        assert abs(round(pd * c.fire_objects) - c.detected_objects) <= 1
    strict, info2 = confirm_relative(model, images, masks, groups, pf_target=0.01)
    assert info2["val_rates"]["fixed"][1] <= 0.01 and info2["val_feasible"]
    assert strict.core_z != chosen.core_z or strict.plateau_bonus != chosen.plateau_bonus


def test_plateau_bonus_needs_a_plateau_not_a_noise_maximum() -> None:
    # frames of bare terrain: their top level is a few pixels of noise after JPEG, which the
    # plateau bonus alone would confirm somewhere in a long mission
    images, masks = make_set(
        300, "ir", seed=55, jpeg_quality=40, fire_prob=0.0, distractor_prob=0.0
    )
    model = FireDetector.load("ir").model
    assert model.plateau_min >= 10
    shipped = agc_counts(images, masks, FireDetector(model).mask)
    no_min = agc_counts(images, masks, FireDetector(replace(model, plateau_min=0)).mask)
    assert shipped.false_frames <= 1 < no_min.false_frames
