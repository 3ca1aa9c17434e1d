"""Characterization of fire detection by P_D and P_F (paper §3.1.3, Table I) and JPEG curves.

Exactly the paper's definitions:

* ``P_D`` = fire alarms correctly detected / fire alarms present in the set. A fire alarm
  present is a connected region (8-adjacency) of a ground-truth mask; it is detected when a
  detected blob overlaps it by at least one pixel.
* ``P_F`` = images in which the algorithm detected fire incorrectly / images in the set. An
  image counts once when any detected blob overlaps no ground-truth fire.

Pixel precision/recall/F1 over the whole set are reported as well when masks exist. The
detector is any callable mapping an image to its final (corrected, small blobs removed) mask.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import cv2
import numpy as np

from aiip._checks import check_mask
from aiip.labelled import box_pixels, check_pairs

__all__ = [
    "Characterization",
    "box_outcome",
    "characterize",
    "characterize_boxes",
    "format_table_i",
    "frame_outcome",
    "jpeg_curve",
]


@dataclass(frozen=True)
class Characterization:
    """Counts and rates of one detector on one image set (paper §3.1.3)."""

    sensor: str
    images: int
    fire_objects: int
    detected_objects: int
    false_images: int
    pd: float
    pf: float
    pixel_precision: float
    pixel_recall: float
    pixel_f1: float
    #: detected regions touching no fire (summed over images)
    false_blobs: int = 0
    #: box sets: detected regions inside a distractor-class box (None without boxes)
    distractor_flags: int | None = None
    #: "mask" (pixel ground truth) or "boxes" (YOLO boxes: object level only)
    truth: str = "mask"
    #: images showing fire, and those of them where at least one fire object was detected
    fire_images: int = 0
    fire_images_detected: int = 0

    def to_dict(self) -> dict:
        return asdict(self)


def frame_outcome(
    truth: np.ndarray, detected: np.ndarray
) -> tuple[int, int, bool, int, int, int, int]:
    """Per-frame counts: (fire objects, detected objects, false detection?, TP, FP, FN pixels,
    false regions)."""
    t = np.ascontiguousarray(check_mask(truth, name="truth")).view(np.uint8)
    d = np.ascontiguousarray(check_mask(detected, t.shape, "detected")).view(np.uint8)
    n_t, lab_t = cv2.connectedComponents(t, connectivity=8)
    n_d, lab_d = cv2.connectedComponents(d, connectivity=8)
    both = (t & d).view(bool)
    hit_truth = np.unique(lab_t[both])
    hit_det = np.unique(lab_d[both])
    tp = int(both.sum())
    n_det_px = int(d.sum())
    n_true_px = int(t.sum())
    hit_truth = hit_truth[hit_truth > 0]
    hit_det = hit_det[hit_det > 0]
    false_regions = (n_d - 1) - hit_det.size
    return (
        n_t - 1,
        int(hit_truth.size),
        bool(false_regions > 0),
        tp,
        n_det_px - tp,
        n_true_px - tp,
        int(false_regions),
    )


def characterize(
    images: Sequence[np.ndarray],
    masks: Sequence[np.ndarray],
    detect: Callable[[np.ndarray], np.ndarray],
    *,
    sensor: str,
) -> Characterization:
    """P_D, P_F and pixel precision/recall/F1 of ``detect`` on image/mask pairs (§3.1.3)."""
    check_pairs(images, masks)
    objects = detected = false_images = tp = fp = fn = false_blobs = fire_images = seen = 0
    for img, mask in zip(images, masks, strict=True):
        o, d, f, a, b, c, fb = frame_outcome(mask, detect(img))
        objects += o
        detected += d
        fire_images += o > 0
        seen += d > 0
        false_images += f
        false_blobs += fb
        tp, fp, fn = tp + a, fp + b, fn + c
    precision = tp / (tp + fp) if tp + fp else 1.0
    recall = tp / (tp + fn) if tp + fn else 1.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    return Characterization(
        sensor=sensor,
        images=len(images),
        fire_objects=objects,
        detected_objects=detected,
        false_images=false_images,
        pd=detected / objects if objects else 1.0,
        pf=false_images / len(images),
        pixel_precision=precision,
        pixel_recall=recall,
        pixel_f1=f1,
        false_blobs=false_blobs,
        fire_images=fire_images,
        fire_images_detected=seen,
    )


def box_outcome(
    boxes: np.ndarray,
    detected: np.ndarray,
    fire_classes: Sequence[int] = (0,),
    distractor_classes: Sequence[int] | None = None,
) -> tuple[int, int, int, int]:
    """Object-level counts of one frame against YOLO boxes: (fire boxes, fire boxes with a
    detected region inside, detected regions outside every fire box, of those the ones inside
    a distractor box).

    A region is *inside* a box when its centroid is. ``distractor_classes=None`` means every
    class that is not a fire class; regions in boxes of other classes count as neither.
    """
    d = np.ascontiguousarray(check_mask(detected, name="detected")).view(np.uint8)
    shape = d.shape
    b = np.asarray(boxes, np.float64).reshape(-1, 5)
    cls = b[:, 0].astype(int)
    is_fire = np.isin(cls, list(fire_classes))
    is_dis = ~is_fire if distractor_classes is None else np.isin(cls, list(distractor_classes))
    px = box_pixels(b, shape)
    n, _, _, cent = cv2.connectedComponentsWithStats(d, connectivity=8)
    c = cent[1:]  # (R, 2) centroids (u, v) of the detected regions
    inside = (  # (R, B): region centroid inside box
        (c[:, None, 0] >= px[None, :, 0])
        & (c[:, None, 0] < px[None, :, 2])
        & (c[:, None, 1] >= px[None, :, 1])
        & (c[:, None, 1] < px[None, :, 3])
    )
    found = int(np.count_nonzero(inside[:, is_fire].any(axis=0)))
    in_fire = inside[:, is_fire].any(axis=1)
    other = inside[:, ~is_fire & ~is_dis].any(axis=1)
    false = ~in_fire & ~other
    flagged = false & inside[:, is_dis].any(axis=1)
    return int(is_fire.sum()), found, int(false.sum()), int(flagged.sum())


def characterize_boxes(
    images: Sequence[np.ndarray],
    boxes: Sequence[np.ndarray],
    detect: Callable[[np.ndarray], np.ndarray],
    *,
    sensor: str,
    fire_classes: Sequence[int] = (0,),
    distractor_classes: Sequence[int] | None = None,
) -> Characterization:
    """P_D / P_F of ``detect`` against YOLO boxes (object level, :func:`box_outcome`).

    ``P_D`` = fire boxes with a detected region inside / fire boxes; ``P_F`` = images with a
    detected region outside every fire box / images. Pixel figures are not defined for boxes
    (NaN).
    """
    if len(images) != len(boxes) or not images:
        raise ValueError(
            f"images/boxes: expected equal non-zero counts, got {len(images)}/{len(boxes)}"
        )
    objects = found = false_images = false_blobs = flagged = fire_images = seen = 0
    for img, bx in zip(images, boxes, strict=True):
        o, f, fb, fl = box_outcome(bx, detect(img), fire_classes, distractor_classes)
        objects, found, flagged = objects + o, found + f, flagged + fl
        fire_images, seen = fire_images + (o > 0), seen + (f > 0)
        false_blobs += fb
        false_images += fb > 0
    nan = float("nan")
    return Characterization(
        sensor=sensor,
        images=len(images),
        fire_objects=objects,
        detected_objects=found,
        false_images=false_images,
        pd=found / objects if objects else 1.0,
        pf=false_images / len(images),
        pixel_precision=nan,
        pixel_recall=nan,
        pixel_f1=nan,
        false_blobs=false_blobs,
        distractor_flags=flagged,
        truth="boxes",
        fire_images=fire_images,
        fire_images_detected=seen,
    )


def jpeg_curve(
    images: Sequence[np.ndarray],
    truths: Sequence[np.ndarray],
    detect: Callable[[np.ndarray], np.ndarray],
    qualities: Sequence[int],
    *,
    sensor: str,
    compress: Callable[[np.ndarray, int], np.ndarray],
    boxes: bool = False,
    **box_kwargs: object,
) -> list[dict]:
    """P_D / P_F against JPEG quality (paper §6): ``images`` are uncompressed originals, each
    quality recompresses them with ``compress(img, q)`` before ``detect``. ``truths`` are masks,
    or YOLO boxes with ``boxes=True`` (then ``box_kwargs`` go to :func:`characterize_boxes`)."""
    curve = []
    for q in sorted({int(q) for q in qualities}):
        if not 1 <= q <= 100:
            raise ValueError(f"jpeg quality: expected 1..100, got {q}")
        frames = [compress(i, q) for i in images]
        if boxes:
            c = characterize_boxes(frames, truths, detect, sensor=sensor, **box_kwargs)
        else:
            c = characterize(frames, truths, detect, sensor=sensor)
        curve.append({"quality": q, "pd": c.pd, "pf": c.pf})
    return curve


def format_table_i(results: Sequence[Characterization]) -> str:
    """The layout of the paper's Table I: one column per sensor, rows P_D and P_F (%)."""
    cols = [r.sensor.upper() if r.sensor == "ir" else r.sensor.capitalize() for r in results]
    width = max([8, *(len(c) for c in cols)])
    lines = [
        "CHARACTERIZATION OF FIRE SEGMENTATION ALGORITHMS",
        "      " + "".join(c.rjust(width) for c in cols),
    ]
    lines.append("P_D   " + "".join(f"{100 * r.pd:.1f}%".rjust(width) for r in results))
    lines.append("P_F   " + "".join(f"{100 * r.pf:.1f}%".rjust(width) for r in results))
    for r in results:
        line = (
            f"  {r.sensor}: {r.images} images, {r.detected_objects}/{r.fire_objects} fire objects "
            f"detected (fire seen in {r.fire_images_detected}/{r.fire_images} images with fire), "
            f"{r.false_images} images with a false detection ({r.false_blobs} false "
            "blobs"
        )
        if r.distractor_flags is not None:
            line += f", {r.distractor_flags} on distractor boxes"
        line += ")"
        if r.truth == "mask":
            line += f"; pixels P={r.pixel_precision:.3f} R={r.pixel_recall:.3f} F1={r.pixel_f1:.3f}"
        lines.append(line)
    return "\n".join(lines)
