"""Fire blobs: connected regions of a corrected mask, ready for geolocation (paper §3.1, §3.2)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from aiip._checks import check_mask

__all__ = ["Blob", "extract_blobs"]


@dataclass(frozen=True)
class Blob:
    """One connected fire region in pixel coordinates (``u`` column, ``v`` row, 0-based centres).

    Attributes
    ----------
    centroid
        (2,) float
        Mean pixel position ``(u, v)``: the image measure m of the alarm (paper §3.2).
    covariance
        (2, 2) float
        Covariance of the region's pixel positions, C_o of paper §3.2 (the object's extent as an
        uncertainty on where in the region the fire point is), plus 1/12 px² per axis for the
        pixel's own extent so a one-pixel blob still has a positive-definite covariance.
    area : int
        Number of pixels.
    bbox
        (u0, v0, width, height)
        Bounding box in pixels.
    """

    centroid: np.ndarray
    covariance: np.ndarray
    area: int
    bbox: tuple[int, int, int, int]


def extract_blobs(mask: np.ndarray, *, min_area: int = 1, connectivity: int = 8) -> list[Blob]:
    """Connected fire regions of ``mask`` with centroid, pixel covariance C_o and area (§3.2).

    Moments of all regions come from one labelling pass and ``numpy.bincount`` sums, so the cost
    does not grow with a Python loop over pixels.

    Parameters
    ----------
    mask
        HxW bool (non-zero = fire)
        Corrected segmentation.
    min_area : int
        Regions with fewer pixels are dropped.
    connectivity
        4 or 8
        Pixel adjacency.

    Returns
    -------
    list of Blob
        Largest first.

    Examples
    --------
    >>> m = np.zeros((4, 6), bool); m[1:3, 2:5] = True
    >>> b = extract_blobs(m)[0]
    >>> b.area, b.centroid.tolist()
    (6, [3.0, 1.5])
    """
    if connectivity not in (4, 8):
        raise ValueError(f"connectivity: expected 4 or 8, got {connectivity}")
    if min_area < 1:
        raise ValueError(f"min_area: expected >= 1, got {min_area}")
    m = np.ascontiguousarray(check_mask(mask)).view(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=connectivity)
    if n <= 1:
        return []
    keep = np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] >= min_area) + 1
    if keep.size == 0:
        return []
    vs, us = np.nonzero(labels)
    lab = labels[vs, us]
    us = us.astype(np.float64)
    vs = vs.astype(np.float64)
    area = np.bincount(lab, minlength=n).astype(np.float64)
    su, sv = np.bincount(lab, us, n), np.bincount(lab, vs, n)
    suu, svv, suv = (
        np.bincount(lab, us * us, n),
        np.bincount(lab, vs * vs, n),
        np.bincount(lab, us * vs, n),
    )
    blobs = []
    for k in keep[np.argsort(-stats[keep, cv2.CC_STAT_AREA], kind="stable")]:
        a = area[k]
        mu, mv = su[k] / a, sv[k] / a
        cuu = suu[k] / a - mu * mu + 1.0 / 12.0
        cvv = svv[k] / a - mv * mv + 1.0 / 12.0
        cuv = suv[k] / a - mu * mv
        x, y, w, h = (int(s) for s in stats[k, :4])
        blobs.append(
            Blob(
                centroid=np.array([mu, mv]),
                covariance=np.array([[cuu, cuv], [cuv, cvv]]),
                area=int(a),
                bbox=(x, y, w, h),
            )
        )
    return blobs
