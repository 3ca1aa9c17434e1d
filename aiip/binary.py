"""Binary correction of segmented fire masks (paper §3.1, after Haralick & Shapiro 1992)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from aiip._checks import check_mask

__all__ = [
    "Correction",
    "binary_correction",
    "confirm_regions",
    "correct_and_confirm",
    "remove_small",
]

_CROSS = np.ones((3, 3), np.uint8)


@dataclass(frozen=True)
class Correction:
    """Parameters of :func:`binary_correction`.

    Attributes
    ----------
    min_neighbors : int
        A fire pixel with fewer fire pixels among its 8 neighbours is isolated noise and removed.
    fill_neighbors : int
        A background pixel with at least this many fire neighbours is a hole and filled.
    closing : int
        Side of the square structuring element of a final closing (0 or 1 disables it): joins the
        fragments of one flame split by dark smoke or JPEG blocking.
    """

    min_neighbors: int = 2
    fill_neighbors: int = 5
    closing: int = 3

    def __post_init__(self) -> None:
        if not 0 <= self.min_neighbors <= 8 or not 1 <= self.fill_neighbors <= 9:
            raise ValueError("Correction: min_neighbors must be 0..8 and fill_neighbors 1..9")
        if self.closing < 0:
            raise ValueError(f"Correction.closing: expected >= 0, got {self.closing}")


def binary_correction(mask: np.ndarray, params: Correction | None = None) -> np.ndarray:
    """Remove isolated fire pixels and fill isolated background pixels (paper §3.1).

    Neighbour counts come from one 3x3 box filter, so the correction costs a few whole-frame
    passes regardless of the number of regions.

    Parameters
    ----------
    mask : HxW bool (or numeric, non-zero = fire)
        Raw segmentation.
    params : Correction, optional
        Thresholds; the defaults suit 320x240 mission frames.

    Returns
    -------
    numpy.ndarray
        Corrected bool mask of the same shape.

    Examples
    --------
    >>> m = np.zeros((5, 5), bool); m[2, 2] = True
    >>> bool(binary_correction(m).any())
    False
    """
    p = params or Correction()
    m = np.ascontiguousarray(check_mask(mask)).view(np.uint8)
    # 3x3 sum including the centre pixel; border pixels see a zero outside.
    counts = cv2.boxFilter(m, -1, (3, 3), normalize=False, borderType=cv2.BORDER_CONSTANT)
    # numpy compares: OpenCV would read a 1x1 or 4x1 array as a scalar
    out = ((counts >= p.min_neighbors + 1) & (m > 0)) | (counts >= p.fill_neighbors)
    out = out.view(np.uint8)
    if p.closing > 1:
        kernel = np.ones((p.closing, p.closing), np.uint8)
        # default border: the closing neither grows nor erodes regions touching the frame edge
        out = cv2.morphologyEx(out, cv2.MORPH_CLOSE, kernel)
    return out > 0


def remove_small(mask: np.ndarray, min_area: int) -> np.ndarray:
    """Drop connected regions (8-adjacency) of fewer than ``min_area`` pixels (paper §3.1).

    After :func:`binary_correction` this is the last step before blobs become fire alarms: a
    region of a couple of pixels is below what a mission camera resolves as a fire.
    """
    if min_area < 1:
        raise ValueError(f"min_area: expected >= 1, got {min_area}")
    m = np.ascontiguousarray(check_mask(mask)).view(np.uint8)
    if min_area == 1:
        return m.view(bool).copy()
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    keep = stats[:, cv2.CC_STAT_AREA] >= min_area
    keep[0] = False
    return keep[labels]


def _labels_at(labels: np.ndarray, where: np.ndarray) -> np.ndarray:
    pts = cv2.findNonZero(where)
    if pts is None:
        return np.zeros(0, np.intp)
    pts = pts.reshape(-1, 2)  # (x, y) rows; OpenCV versions differ in the middle axis
    return labels[pts[:, 1], pts[:, 0]].astype(np.intp)


def confirm_regions(
    mask: np.ndarray,
    core: np.ndarray | None,
    *,
    min_area: int = 1,
    core_min: int = 1,
    core_share: float = 0.0,
) -> np.ndarray:
    """Keep the regions of ``mask`` with ``min_area`` pixels of which ``core_min`` (and at least
    the share ``core_share`` of the region's pixels) are ``core``.

    Hysteresis at region level: a fire region is grown from permissive colours / levels but
    confirmed only by strong evidence inside it (a flame's yellow-white core, a saturated IR
    core) that red paint or a warm roof rarely shows. ``core=None`` only applies ``min_area``.
    """
    m = np.ascontiguousarray(check_mask(mask)).view(np.uint8)
    if min_area < 1 or core_min < 0:
        raise ValueError("min_area must be >= 1 and core_min >= 0")
    if cv2.countNonZero(m) == 0:  # most mission frames: nothing to label
        return np.zeros(m.shape, bool)
    # 16-bit labels are much cheaper and cannot overflow below 4 * 65535 pixels (8-adjacency)
    ltype = cv2.CV_16U if m.size <= 4 * 65535 else cv2.CV_32S
    n, labels = cv2.connectedComponents(m, connectivity=8, ltype=ltype)
    if n <= 1:
        return np.zeros(m.shape, bool)
    # areas and core counts from the (few) fire pixels only: cost follows the fire, not the frame
    keep = np.bincount(_labels_at(labels, m), minlength=n) >= min_area
    if core is not None and (core_min > 0 or core_share > 0):
        c = np.ascontiguousarray(check_mask(core, m.shape, "core") & (m > 0)).view(np.uint8)
        n_core = np.bincount(_labels_at(labels, c), minlength=n)
        keep &= n_core >= core_min
        if core_share > 0:
            area = np.bincount(_labels_at(labels, m), minlength=n)
            keep &= n_core >= core_share * area
    keep[0] = False
    if keep[1:].all():
        return m.view(bool).copy()
    if n <= 256:  # one cv2.LUT pass instead of numpy fancy indexing
        table = np.zeros(256, np.uint8)
        table[:n] = keep
        return cv2.LUT(labels.astype(np.uint8), table).view(bool)
    return keep[labels]


def correct_and_confirm(
    raw: np.ndarray,
    core: np.ndarray | None,
    params: Correction | None = None,
    *,
    min_area: int = 1,
    core_min: int = 0,
    core_share: float = 0.0,
) -> np.ndarray:
    """:func:`binary_correction` then :func:`confirm_regions`, computed inside the bounding box of
    the raw fire pixels (plus a 2-pixel margin, where both steps see only background, so the
    result is identical to whole-frame processing): fire is a small part of a mission frame."""
    p = params or Correction()
    r = np.ascontiguousarray(check_mask(raw)).view(np.uint8)
    out = np.zeros(r.shape, bool)
    x, y, w, h = cv2.boundingRect(r) if r.shape[0] * r.shape[1] > 4 else (0, 0, *r.shape[::-1])
    if w == 0 or h == 0:
        return out
    pad = max(2, (p.closing + 1) // 2 + 1)
    y0, y1 = max(0, y - pad), min(r.shape[0], y + h + pad)
    x0, x1 = max(0, x - pad), min(r.shape[1], x + w + pad)
    c = None if core is None else check_mask(core, r.shape, "core")[y0:y1, x0:x1]
    corrected = binary_correction(r[y0:y1, x0:x1].view(bool), p)
    out[y0:y1, x0:x1] = confirm_regions(
        corrected, c, min_area=min_area, core_min=core_min, core_share=core_share
    )
    return out
