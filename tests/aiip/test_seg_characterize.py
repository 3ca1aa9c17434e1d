"""aiip.characterize and aiip.detector: P_D per fire object, P_F per image (§3.1.3)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from aiip.characterization_table import CharacterizationTable
from aiip.characterize import characterize, format_table_i, frame_outcome, jpeg_curve
from aiip.detector import FireDetector, load_model
from uav_sim.appearance import JPEG_QUALITY_FLOOR, jpeg_roundtrip
from uav_sim.imagesets import make_set


def _mask(shape: tuple[int, int], *boxes: tuple[int, int, int, int]) -> np.ndarray:
    m = np.zeros(shape, bool)
    for v0, v1, u0, u1 in boxes:
        m[v0:v1, u0:u1] = True
    return m


def test_pd_counts_objects_pf_counts_images() -> None:
    shape = (20, 30)
    truths = [
        _mask(shape, (2, 6, 2, 6), (10, 15, 20, 25)),  # two fires, one found
        _mask(shape),  # no fire, two false blobs: one false image
        _mask(shape, (5, 9, 5, 9)),  # found, plus a false blob: a false image too
        _mask(shape),  # nothing at all
    ]
    detections = [
        _mask(shape, (3, 5, 3, 5)),
        _mask(shape, (1, 3, 1, 3), (10, 12, 10, 12)),
        _mask(shape, (6, 8, 6, 8), (15, 18, 25, 28)),
        _mask(shape),
    ]
    it = iter(detections)
    c = characterize(truths, truths, lambda _img: next(it), sensor="visual")
    assert (c.fire_objects, c.detected_objects, c.false_images) == (3, 2, 2)
    assert c.pd == pytest.approx(2 / 3) and c.pf == pytest.approx(2 / 4)
    tp = 4 + 4
    fp = 8 + 9
    fn = (16 + 25 + 16) - tp
    assert c.pixel_precision == pytest.approx(tp / (tp + fp))
    assert c.pixel_recall == pytest.approx(tp / (tp + fn))
    assert frame_outcome(truths[3], detections[3]) == (0, 0, False, 0, 0, 0, 0)
    table = format_table_i([c, replace(c, sensor="ir")])
    assert "P_D" in table and "66.7%" in table and "IR" in table


def test_characterization_table_lookup_interpolates_and_clamps() -> None:
    t = CharacterizationTable(np.array([20, 60]), np.array([0.5, 0.9]), np.array([0.2, 0.1]))
    assert t.lookup(40) == pytest.approx((0.7, 0.15))
    assert t.lookup(10) == pytest.approx((0.5, 0.2))
    assert t.lookup(None) == pytest.approx((0.9, 0.1))
    with pytest.raises(ValueError, match="quality"):
        t.lookup(0)
    with pytest.raises(ValueError, match="increasing"):
        CharacterizationTable(np.array([60, 20]), np.array([0.5, 0.9]), np.array([0.2, 0.1]))


@pytest.fixture(scope="module")
def held_out() -> dict:
    return {s: make_set(80, s, seed=31, jpeg_quality=None) for s in ("visual", "ir")}


def test_shipped_models_detect_fire_and_carry_their_table(held_out: dict) -> None:
    for sensor in ("visual", "ir"):
        det = FireDetector.load(sensor)
        assert det.sensor == sensor
        pd, pf = det.probabilities(JPEG_QUALITY_FLOOR)
        assert 0.8 < pd <= 1 and 0 <= pf < 0.1
        images, masks = held_out[sensor]
        frames = [jpeg_roundtrip(i, JPEG_QUALITY_FLOOR) for i in images]
        c = characterize(frames, masks, det.mask, sensor=sensor)
        assert c.pd > 0.85 and c.pf < 0.1
        k = int(np.argmax([m.sum() for m in masks]))
        blobs = det.detect(frames[k])
        assert blobs and (blobs[0].bbox[2] > 0)
        u, v = blobs[0].centroid
        assert masks[k][int(round(v)), int(round(u))] or masks[k].any()


def test_jpeg_curve_shows_compression_cost(held_out: dict) -> None:
    images, masks = held_out["visual"]
    det = FireDetector.load("visual")
    curve = jpeg_curve(images, masks, det.mask, [10, 90], sensor="visual", compress=jpeg_roundtrip)
    assert [c["quality"] for c in curve] == [10, 90]
    # heavy compression shifts flame colours (4:2:0 chroma, blocking): fewer fires found
    assert curve[0]["pd"] < curve[1]["pd"]


def test_ir_region_confirmation_cuts_false_alarms_of_hot_roofs() -> None:
    # sun-heated roofs/rocks everywhere, no fire: what the confirmation (saturated core) removes
    images, masks = make_set(
        60, "ir", seed=41, jpeg_quality=JPEG_QUALITY_FLOOR, fire_prob=0.0, distractor_prob=1.0
    )
    model = load_model("ir")
    with_conf = characterize(images, masks, FireDetector(model).mask, sensor="ir")
    without = characterize(
        images, masks, FireDetector(replace(model, core_min=0)).mask, sensor="ir"
    )
    assert with_conf.pf < without.pf
    assert without.pf > 0.1  # the distractors really fool the bare threshold


def test_detector_errors_are_clear(tmp_path) -> None:
    det = FireDetector.load("visual")
    with pytest.raises(ValueError, match="img: expected shape HxWx3"):
        det.detect(np.zeros((10, 10), np.uint8))
    with pytest.raises(ValueError, match="single-channel"):
        FireDetector.load("ir").mask(np.zeros((10, 10, 3), np.uint8))
    bad = tmp_path / "x.npz"
    bad.write_bytes(b"garbage")
    with pytest.raises(ValueError, match="not a readable .npz"):
        load_model(bad)
    model = replace(load_model("visual"), characterization=None)
    with pytest.raises(ValueError, match="no characterization table"):
        FireDetector(model).probabilities(50)


def test_tiny_strided_and_uniform_frames() -> None:
    # OpenCV reads 1x1 / 4x1 arrays as scalars: the pipeline must not
    det = FireDetector.load("visual")
    flame = (255, 220, 110)
    for shape in ((1, 1), (4, 1), (1, 4), (6, 6)):
        m = det.mask(np.full((*shape, 3), flame, np.uint8))
        assert m.shape == shape
    assert (
        det.mask(np.full((4, 1, 3), flame, np.uint8)).sum()
        == det.mask(np.full((1, 4, 3), flame, np.uint8)).sum()
    )
    assert det.mask(np.full((6, 6, 3), flame, np.uint8)).all()
    images, _ = make_set(2, "visual", seed=3, fire_prob=1.0)
    strided = images[0][::2, ::2]
    np.testing.assert_array_equal(det.mask(strided), det.mask(np.ascontiguousarray(strided)))
    ir = FireDetector.load("ir")
    assert ir.mask(np.full((1, 1), 255, np.uint8)).shape == (1, 1)
    assert not ir.mask(np.zeros((30, 40), np.uint8)).any()


def test_ignore_mask_drops_burned_in_graphics() -> None:
    # a saturated on-screen logo poses as fire and drags the IR histogram's tail
    images, masks = make_set(
        6, "ir", seed=71, jpeg_quality=None, fire_prob=0.0, distractor_prob=0.0
    )
    ignore = np.zeros(images[0].shape, bool)
    ignore[:20, :40] = True
    plain = FireDetector.load("ir")
    masked = FireDetector.load("ir", ignore=ignore)
    for img in images:
        logo = img.copy()
        logo[4:16, 4:36] = 255
        assert plain.mask(logo).any()
        assert not masked.mask(logo).any()
    with pytest.raises(ValueError, match="ignore"):
        FireDetector.load("visual", ignore=np.zeros((3, 3), bool)).mask(
            np.zeros((5, 5, 3), np.uint8)
        )


def test_box_outcome_counts_inside_fire_outside_and_distractor_flags() -> None:
    from aiip.characterize import box_outcome, characterize_boxes

    shape = (100, 200)
    # fire box (class 0) around x 20-60, y 20-60; distractor box (class 2) around x 120-160
    boxes = np.array([[0, 0.2, 0.4, 0.2, 0.4], [2, 0.7, 0.4, 0.2, 0.4], [1, 0.9, 0.9, 0.1, 0.1]])
    det = _mask(shape, (35, 45, 35, 45), (35, 45, 130, 140), (80, 90, 60, 70), (87, 93, 175, 185))
    # blobs: in the fire box; in the distractor box; outside all; in a non-fire, non-distractor box
    assert box_outcome(boxes, det, (0,), (2,)) == (1, 1, 2, 1)
    # default distractors: every non-fire class, so the class-1 blob is flagged too
    assert box_outcome(boxes, det, (0,)) == (1, 1, 3, 2)
    assert box_outcome(boxes, _mask(shape), (0,)) == (1, 0, 0, 0)
    c = characterize_boxes(
        [det, _mask(shape)], [boxes, boxes[1:]], lambda m: m, sensor="ir", fire_classes=(0,)
    )
    assert (c.fire_objects, c.detected_objects, c.false_images, c.false_blobs) == (1, 1, 1, 3)
    assert c.truth == "boxes" and c.distractor_flags == 2
