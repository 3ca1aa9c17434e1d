"""aiip.ir_threshold: ANFIS threshold selection from multiresolution histograms (§3.1.2)."""

from __future__ import annotations

import numpy as np
import pytest

from aiip.ir_threshold import (
    IRThresholdModel,
    best_threshold,
    histogram_features,
    iou,
    otsu_threshold,
    train_ir_threshold,
)
from uav_sim.appearance import JPEG_QUALITY_FLOOR
from uav_sim.imagesets import make_set


@pytest.fixture(scope="module")
def trained() -> tuple:
    images, masks = make_set(
        200, "ir", seed=21, jpeg_quality=list(range(JPEG_QUALITY_FLOOR, 96, 10))
    )
    test = make_set(100, "ir", seed=22, jpeg_quality=JPEG_QUALITY_FLOOR)
    return train_ir_threshold(images, masks, seed=0), test


def test_best_threshold_matches_brute_force() -> None:
    rng = np.random.default_rng(0)
    img = rng.integers(0, 200, (30, 40), dtype=np.uint8)
    mask = np.zeros((30, 40), bool)
    mask[10:20, 10:25] = True
    img[mask] = rng.integers(150, 256, mask.sum(), dtype=np.uint8)
    t, score = best_threshold(img, mask)
    brute = [iou(img > k, mask) for k in range(256)]
    assert score == pytest.approx(max(brute))
    assert brute[t] == pytest.approx(score)
    assert best_threshold(img, np.zeros_like(mask)) == (int(img.max()), 1.0)


def test_features_are_few_and_bounded() -> None:
    img = np.random.default_rng(1).integers(0, 256, (24, 32), dtype=np.uint8)
    f = histogram_features(img)
    assert f.shape == (3,) and np.all((f >= 0) & (f <= 1))
    with pytest.raises(ValueError, match="single-channel"):
        histogram_features(np.zeros((4, 4, 3), np.uint8))


def test_trained_threshold_beats_otsu_on_held_out_images(trained: tuple) -> None:
    model, (images, masks) = trained
    fire = [i for i, m in enumerate(masks) if m.any()]
    ours = np.mean([iou(images[i] > model.threshold(images[i]), masks[i]) for i in fire])
    otsu = np.mean([iou(images[i] > otsu_threshold(images[i]), masks[i]) for i in fire])
    assert ours > otsu + 0.2
    # generalization: the validation (held-out) error is of the order of the training error
    assert model.meta["val_rmse"] < 2.0 * model.meta["train_rmse"] + 5.0
    assert model.meta["rules"] == 27


def test_ir_model_round_trip_and_wrong_kind(trained: tuple, tmp_path) -> None:
    model, (images, _) = trained
    path = tmp_path / "ir.npz"
    model.save(path)
    again = IRThresholdModel.load(path)
    assert again.threshold(images[0]) == pytest.approx(model.threshold(images[0]))
    np.testing.assert_array_equal(again.segment(images[3]), model.segment(images[3]))
    from aiip.visual_lut import VisualLUT

    with pytest.raises(ValueError, match="holds a 'ir_anfis' model, expected 'visual_lut'"):
        VisualLUT.load(path)
