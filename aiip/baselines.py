"""Untrained fire detectors that every trained model is compared with on the same frames.

* visual: the colour rule of Chen et al. (2004) (:mod:`aiip.colour_rule`);
* infrared: Otsu's threshold, and "the hottest 0.5 % of the pixels" (a fixed-share rule that
  adapts to any gain and offset but always finds something).

Each runs through the same binary correction and minimum area as the model it is compared with
(no region confirmation: that is part of what the model adds), so differences come from the
segmentation rule. Radiometric (non-uint8) frames are rescaled to 8 bits over their own range
first.
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np

from aiip.binary import Correction, correct_and_confirm
from aiip.colour_rule import chen_mask

__all__ = ["HOTTEST_SHARE", "baseline_detectors", "hottest_share_mask", "otsu_mask"]

#: Share of the pixels the "hottest pixels" baseline calls fire.
HOTTEST_SHARE = 0.005


def to_8bit(img: np.ndarray) -> np.ndarray:
    """An infrared frame as uint8: unchanged if it is one, else rescaled over its own range."""
    if img.dtype == np.uint8:
        return img
    f = np.asarray(img, np.float64)
    lo, hi = float(np.nanmin(f)), float(np.nanmax(f))
    return np.round(255.0 * (f - lo) / max(hi - lo, 1e-12)).astype(np.uint8)


def otsu_mask(img: np.ndarray) -> np.ndarray:
    """``img > t`` with Otsu's threshold ``t``."""
    g = to_8bit(img)
    t, _ = cv2.threshold(g, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    return g > t


def hottest_share_mask(img: np.ndarray, share: float = HOTTEST_SHARE) -> np.ndarray:
    """The brightest ``share`` of the pixels (ties at the cut level included)."""
    g = to_8bit(img)
    hist = np.bincount(g.ravel(), minlength=256)
    above = np.cumsum(hist[::-1])[::-1]  # pixels >= level
    level = int(np.flatnonzero(above >= share * g.size).max())
    return g >= level


def baseline_detectors(
    sensor: str, correction: Correction, min_area: int
) -> dict[str, Callable[[np.ndarray], np.ndarray]]:
    """Name -> detector (image -> final bool mask) of the baselines of ``sensor``."""
    rules: dict[str, Callable[[np.ndarray], np.ndarray]]
    if sensor == "visual":
        rules = {"Chen et al. 2004 colour rule": chen_mask}
    else:
        rules = {"Otsu threshold": otsu_mask, "hottest 0.5 % of pixels": hottest_share_mask}

    def wrap(rule: Callable[[np.ndarray], np.ndarray]) -> Callable[[np.ndarray], np.ndarray]:
        return lambda img: correct_and_confirm(rule(img), None, correction, min_area=min_area)

    return {name: wrap(rule) for name, rule in rules.items()}
