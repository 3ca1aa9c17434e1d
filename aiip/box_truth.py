"""Pixel ground truth from YOLO fire boxes, for training a segmenter from box labels.

Real thermal and visual sets mostly come with boxes, while the look-up table and the ANFIS
threshold learn from pixels. Inside a fire box only the fire's own pixels are fire: for
infrared the pixels above the box's Otsu threshold (a fire is the hot mode of its box), for
visual the pixels the colour rule (:mod:`aiip.colour_rule`) accepts; a box where that selects
nothing counts whole. Everything outside the fire boxes is background. This is an
approximation of a hand-drawn mask, documented as such (docs/segmentation.md).
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from aiip.colour_rule import chen_mask
from aiip.labelled import box_pixels

__all__ = ["fire_pixels_in_boxes"]


def _hot_part(patch: np.ndarray) -> np.ndarray:
    p = patch.astype(np.float64)
    lo, hi = float(p.min()), float(p.max())
    if hi <= lo:
        return np.ones(patch.shape, bool)
    p8 = np.round(255.0 * (p - lo) / (hi - lo)).astype(np.uint8)
    t, _ = cv2.threshold(p8, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    return p8 > t


def fire_pixels_in_boxes(
    image: np.ndarray,
    boxes: np.ndarray | None,
    sensor: str,
    fire_classes: Sequence[int] = (0,),
) -> np.ndarray:
    """Bool HxW mask: the fire pixels inside the fire-class boxes of ``image`` (module notes)."""
    h, w = image.shape[:2]
    out = np.zeros((h, w), bool)
    if boxes is None or len(boxes) == 0:
        return out
    b = np.asarray(boxes, np.float64).reshape(-1, 5)
    b = b[np.isin(b[:, 0].astype(int), list(fire_classes))]
    for x0, y0, x1, y1 in box_pixels(b, (h, w)):  # one patch per labelled fire
        if x1 <= x0 or y1 <= y0:
            continue
        patch = image[y0:y1, x0:x1]
        sel = chen_mask(patch) if sensor == "visual" else _hot_part(patch)
        out[y0:y1, x0:x1] |= sel if sel.any() else True
    return out
