"""The colour-rule fire baseline of Chen, Wu & Chiou (ICIP 2004), for comparison with the LUT.

Chen et al. classify a pixel as flame when

1. ``R > R_T`` (red dominates a flame's light),
2. ``R >= G > B`` (flame hues run from red to yellow),
3. ``S >= (255 - R) * S_T / R_T`` (saturation falls as red brightens to white; ``S`` the HSV
   saturation on 0..255).

with ``R_T`` 115-135 and ``S_T`` 55-65 in the paper; the middle values are the defaults. It needs
no training, which makes it the baseline every trained table must beat on real photos
(``comets characterize`` reports it on the same images), and a prior for training
(:func:`aiip.visual_lut.train_visual_lut`).
"""

from __future__ import annotations

import cv2
import numpy as np

from aiip._checks import check_rgb

__all__ = ["CHEN_R_T", "CHEN_S_T", "chen_cells", "chen_mask"]

CHEN_R_T = 125.0
CHEN_S_T = 60.0


def _rule(r: np.ndarray, g: np.ndarray, b: np.ndarray, s: np.ndarray, r_t: float, s_t: float):
    return (r > r_t) & (r >= g) & (g > b) & (s >= (255.0 - r) * s_t / r_t)


def chen_mask(img: np.ndarray, r_t: float = CHEN_R_T, s_t: float = CHEN_S_T) -> np.ndarray:
    """Bool HxW mask of the pixels of an RGB uint8 image that satisfy Chen's three rules."""
    img = check_rgb(img)
    r, g, b = (img[..., c].astype(np.int16) for c in range(3))
    if img.shape[0] * img.shape[1] <= 4:  # OpenCV may read tiny arrays as scalars
        mx, mn = img.max(axis=2).astype(np.float64), img.min(axis=2).astype(np.float64)
        s = np.where(mx > 0, 255.0 * (mx - mn) / np.maximum(mx, 1), 0.0)
    else:
        s = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_RGB2HSV)[..., 1]
    return _rule(r, g, b, s.astype(np.float64), r_t, s_t)


def chen_cells(grid: tuple[int, int, int], r_t: float = CHEN_R_T, s_t: float = CHEN_S_T):
    """Chen's rule evaluated at the centre colour of every cell of an RGB ``grid`` (float 0/1
    array of that shape): the colour-rule prior of the look-up table."""
    axes = [(np.arange(n) + 0.5) * (256.0 / n) for n in grid]
    r, g, b = np.meshgrid(*axes, indexing="ij")
    mx, mn = np.maximum(np.maximum(r, g), b), np.minimum(np.minimum(r, g), b)
    s = np.where(mx > 0, 255.0 * (mx - mn) / np.maximum(mx, 1e-9), 0.0)
    return _rule(r, g, b, s, r_t, s_t).astype(np.float64)
