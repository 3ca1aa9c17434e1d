"""aiip.visual_lut: RGB look-up table trained by Gaussian add/subtract (§3.1.1)."""

from __future__ import annotations

import numpy as np
import pytest

from aiip.visual_lut import GRID, VisualLUT, pr_curve, rgb_histograms, train_visual_lut
from uav_sim.appearance import JPEG_QUALITY_FLOOR
from uav_sim.imagesets import make_set


@pytest.fixture(scope="module")
def sim_sets() -> tuple:
    train = make_set(160, "visual", seed=11, jpeg_quality=list(range(JPEG_QUALITY_FLOOR, 96, 10)))
    test = make_set(80, "visual", seed=12, jpeg_quality=JPEG_QUALITY_FLOOR)
    return train, test


@pytest.fixture(scope="module")
def model(sim_sets: tuple) -> VisualLUT:
    (images, masks), _ = sim_sets
    return train_visual_lut(images, masks, seed=0)


def test_class_normalization_recovers_fire_colours_literal_histogram_loses(sim_sets: tuple) -> None:
    # the paper's add/subtract without normalization: background outnumbers fire ~100:1, so
    # every colour cell fire shares with background goes negative and that fire is lost
    from scipy.ndimage import gaussian_filter

    (images, masks), _ = sim_sets
    fire, bg = rgb_histograms(images, masks)
    assert fire.sum() < 0.05 * bg.sum()

    def smooth(h: np.ndarray) -> np.ndarray:
        return gaussian_filter(h.reshape(GRID), (1.0, 2.0, 1.0), mode="constant").ravel()

    literal = smooth(fire) - smooth(bg)
    normalized = smooth(fire / fire.sum()) - smooth(bg / bg.sum())
    recall_literal = fire[literal > 0].sum() / fire.sum()
    recall_normalized = fire[normalized > 0].sum() / fire.sum()
    assert recall_normalized > 0.95
    assert recall_literal < recall_normalized - 0.15


def test_trained_table_segments_fire_pixels(model: VisualLUT, sim_sets: tuple) -> None:
    _, (images, masks) = sim_sets
    tp = fp = fn = 0
    for img, m in zip(images, masks, strict=True):
        seg = model.segment(img)
        tp += int((seg & m).sum())
        fp += int((seg & ~m).sum())
        fn += int((~seg & m).sum())
    assert tp / (tp + fp) > 0.6 and tp / (tp + fn) > 0.5
    assert model.meta["val_images"] > 0 and model.pr is not None
    # the chosen threshold sits on the stored validation curve
    assert np.isclose(model.pr.thresholds, model.threshold).any()


def test_save_load_round_trip(model: VisualLUT, sim_sets: tuple, tmp_path) -> None:
    path = tmp_path / "lut.npz"
    model.save(path)
    again = VisualLUT.load(path)
    img = sim_sets[1][0][0]
    np.testing.assert_array_equal(again.segment(img), model.segment(img))
    assert again.threshold == model.threshold and again.core_min == model.core_min
    assert again.meta == model.meta


def test_pr_curve_is_monotone_in_recall() -> None:
    rng = np.random.default_rng(0)
    labels = rng.random(5000) < 0.1
    scores = np.where(labels, rng.normal(2, 1, 5000), rng.normal(0, 1, 5000)) + 3
    c = pr_curve(scores, labels)
    assert np.all(np.diff(c.thresholds) < 0)  # thresholds descend, so recall grows
    assert np.all(np.diff(c.recall) >= -1e-12)
    assert c.precision[0] > c.precision[-1]


def test_bad_inputs_are_clear_errors(model: VisualLUT, tmp_path) -> None:
    with pytest.raises(ValueError, match=r"img: expected shape HxWx3"):
        model.segment(np.zeros((10, 10), np.uint8))
    with pytest.raises(ValueError, match="img: expected dtype uint8"):
        model.segment(np.zeros((10, 10, 3), np.float32))
    with pytest.raises(ValueError, match=r"masks\[0\]: shape"):
        rgb_histograms([np.zeros((4, 4, 3), np.uint8)], [np.zeros((5, 4), bool)])
    with pytest.raises(ValueError, match="no fire pixels"):
        train_visual_lut([np.zeros((4, 4, 3), np.uint8)] * 3, [np.zeros((4, 4), bool)] * 3)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a readable .npz"):
        VisualLUT.load(bad)
    with pytest.raises(ValueError, match="does not exist"):
        VisualLUT.load(tmp_path / "missing.npz")


def test_training_on_channel_jpeg_helps_on_compressed_frames() -> None:
    # paper §6: train on frames compressed as the channel compresses them
    from aiip.characterize import characterize
    from aiip.detector import FireDetector
    from uav_sim.imagesets import random_scene, render_set

    rng = np.random.default_rng(51)
    scenes = [random_scene(rng) for _ in range(160)]
    raw = render_set(scenes, "visual", seed=1, jpeg_quality=None)
    comp = render_set(scenes, "visual", seed=1, jpeg_quality=[20, 30, 40])
    test = render_set([random_scene(rng) for _ in range(80)], "visual", seed=2, jpeg_quality=20)
    f1 = {}
    for name, (images, masks) in (("raw", raw), ("jpeg", comp)):
        model = train_visual_lut(images, masks, core_min=0)
        f1[name] = characterize(*test, FireDetector(model).mask, sensor="visual").pixel_f1
    assert f1["jpeg"] > f1["raw"] + 0.05


def test_confirmation_from_simulated_frames_alone_ignores_the_photos(sim_sets: tuple) -> None:
    # the shipped recipe's SIM_CORE: photos shape the segmentation table, not the confirmation
    (images, masks), _ = sim_sets
    sims, sim_masks = images[:60], masks[:60]
    rng = np.random.default_rng(4)
    photo = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
    photo[10:30, 10:40] = (250, 140, 40)  # an orange "flame" the simulator does not paint
    glow = photo.copy()
    glow[30:40, 40:60] = (240, 120, 30)  # and a flame-lit wall left outside the mask
    fire = np.zeros((48, 64), bool)
    fire[10:30, 10:40] = True
    kw = dict(
        seed=0,
        group_shares={"real": 0.4, "sim": 0.6},
        core_group_shares={"real": 0.0, "sim": 1.0},
        core_val_groups=("sim",),
    )
    models = [
        train_visual_lut(
            [p] * 6 + sims, [fire] * 6 + sim_masks, groups=["real"] * 6 + ["sim"] * 60, **kw
        )
        for p in (photo, glow)
    ]
    assert not np.array_equal(models[0].score, models[1].score)  # the photos did count
    np.testing.assert_array_equal(models[0].core_table, models[1].core_table)
    with pytest.raises(ValueError, match="no validation image"):
        train_visual_lut(
            [photo] * 6 + sims,
            [fire] * 6 + sim_masks,
            groups=["real"] * 6 + ["sim"] * 60,
            **{**kw, "core_val_groups": ("field",)},
        )
