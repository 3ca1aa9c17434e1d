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

__all__ = ["Characterization", "characterize", "format_table_i", "frame_outcome", "jpeg_curve"]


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

    def to_dict(self) -> dict:
        return asdict(self)


def frame_outcome(truth: np.ndarray, detected: np.ndarray) -> tuple[int, int, bool, int, int, int]:
    """Per-frame counts: (fire objects, detected objects, false detection?, TP, FP, FN pixels)."""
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
    false_det = (n_d - 1) > hit_det.size
    return n_t - 1, int(hit_truth.size), bool(false_det), tp, n_det_px - tp, n_true_px - tp


def characterize(
    images: Sequence[np.ndarray],
    masks: Sequence[np.ndarray],
    detect: Callable[[np.ndarray], np.ndarray],
    *,
    sensor: str,
) -> Characterization:
    """P_D, P_F and pixel precision/recall/F1 of ``detect`` on image/mask pairs (§3.1.3)."""
    if len(images) != len(masks) or not images:
        raise ValueError(
            f"images/masks: expected equal non-zero counts, got {len(images)}/{len(masks)}"
        )
    objects = detected = false_images = tp = fp = fn = 0
    for img, mask in zip(images, masks, strict=True):
        o, d, f, a, b, c = frame_outcome(mask, detect(img))
        objects += o
        detected += d
        false_images += f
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
    )


def jpeg_curve(
    images: Sequence[np.ndarray],
    masks: Sequence[np.ndarray],
    detect: Callable[[np.ndarray], np.ndarray],
    qualities: Sequence[int],
    *,
    sensor: str,
    compress: Callable[[np.ndarray, int], np.ndarray],
) -> list[dict]:
    """P_D / P_F against JPEG quality (paper §6): ``images`` are uncompressed originals, each
    quality recompresses them with ``compress(img, q)`` before ``detect``."""
    curve = []
    for q in sorted({int(q) for q in qualities}):
        if not 1 <= q <= 100:
            raise ValueError(f"jpeg quality: expected 1..100, got {q}")
        c = characterize([compress(i, q) for i in images], masks, detect, sensor=sensor)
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
        lines.append(
            f"  {r.sensor}: {r.images} images, {r.detected_objects}/{r.fire_objects} fire objects "
            f"detected, {r.false_images} images with a false detection; "
            f"pixels P={r.pixel_precision:.3f} R={r.pixel_recall:.3f} F1={r.pixel_f1:.3f}"
        )
    return "\n".join(lines)
