"""Mosaics of overview images (paper §3.3.2, Figure 9: the Karma blimp's mosaic of Lousã).

Consecutive images are registered (:func:`aiip.registration.register_pair`: cluster-constrained
corners, SIFT as fallback, LMedS + Fair, the estimate checked) and chained to a reference image
(the middle one, which halves the longest chain and so its accumulated error). Every image is
warped onto one canvas and blended with feathering weights (distance to the image border), so
seams fade instead of showing exposure steps.
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np

from aiip.homography import apply_h
from aiip.matching import MatchParams
from aiip.registration import Checks, Registration, register_pair

MAX_CANVAS = 12_000  # px per side: beyond this a homography has gone wrong


class Mosaic(NamedTuple):
    image: np.ndarray  # the blended canvas (uint8, same channels as the inputs)
    coverage: np.ndarray  # bool mask of canvas pixels covered by at least one image
    transforms: list[np.ndarray]  # image i pixels -> canvas pixels
    inliers: list[int]  # inlier matches of each consecutive pair (len = n - 1)
    registrations: list[Registration] = []  # each consecutive pair's checked estimate


class PairRejected(ValueError):
    """Consecutive images whose homography did not pass the checks (one-line message)."""


def pairwise_homographies(
    images: list[np.ndarray], params: MatchParams | None = None, checks: Checks | None = None
) -> tuple[list[np.ndarray], list[Registration]]:
    """``H_i`` mapping image ``i + 1`` pixels to image ``i`` pixels, for each consecutive pair,
    each checked by :func:`aiip.registration.register_pair` (the same checks as
    ``comets match``). Raises :class:`PairRejected` naming how many pairs failed, and why."""
    Hs, regs, bad = [], [], []
    for i in range(len(images) - 1):  # loop over image pairs
        reg = register_pair(images[i + 1], images[i], params=params, checks=checks or Checks())
        regs.append(reg)
        if not reg.ok:
            bad.append(f"images {i} and {i + 1}: {reg.reason}")
        Hs.append(reg.H)
    if bad:
        raise PairRejected(
            f"{len(bad)} of {len(regs)} consecutive pairs rejected ({'; '.join(bad)}); "
            "do they overlap?"
        )
    return Hs, regs


def build_mosaic(
    images: list[np.ndarray],
    *,
    reference: int | None = None,
    params: MatchParams | None = None,
    transforms: list[np.ndarray] | None = None,
    checks: Checks | None = None,
) -> Mosaic:
    """Warp ``images`` (RGB or grey ``uint8``, same channels) onto one canvas.

    ``transforms`` (image i → reference pixels) may be given (e.g. from a stabilizer);
    otherwise they are estimated from consecutive pairs.
    """
    if len(images) < 1:
        raise ValueError("images: need at least one image")
    chans = {im.shape[2] if im.ndim == 3 else 1 for im in images}
    if len(chans) != 1 or any(im.dtype != np.uint8 for im in images):
        raise ValueError("images: all must be uint8 with the same number of channels")
    n = len(images)
    ref = n // 2 if reference is None else reference
    if not 0 <= ref < n:
        raise ValueError(f"reference: {ref} outside 0..{n - 1}")
    inliers: list[int] = []
    regs: list[Registration] = []
    if transforms is None:
        pair, regs = pairwise_homographies(images, params, checks)
        inliers = [r.assessment.inliers for r in regs]
        to_ref = [np.eye(3) for _ in range(n)]
        for i in range(ref + 1, n):  # image i -> i-1 -> ... -> ref
            to_ref[i] = to_ref[i - 1] @ pair[i - 1]
        for i in range(ref - 1, -1, -1):  # image i -> i+1 -> ... -> ref
            to_ref[i] = to_ref[i + 1] @ np.linalg.inv(pair[i])
    else:
        if len(transforms) != n:
            raise ValueError(f"transforms: {len(transforms)} given for {n} images")
        to_ref = [np.asarray(H, dtype=np.float64) for H in transforms]
    corners = []
    for im, H in zip(images, to_ref, strict=True):
        h, w = im.shape[:2]
        c = np.array([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1]], dtype=np.float64)
        corners.append(apply_h(H, c))
    allc = np.vstack(corners)
    if not np.all(np.isfinite(allc)):
        raise ValueError("transforms: an image maps to infinity (bad homography)")
    lo, hi = np.floor(allc.min(axis=0)), np.ceil(allc.max(axis=0))
    size = (hi - lo + 1).astype(int)
    if np.any(size > MAX_CANVAS):
        raise ValueError(f"mosaic would be {size[0]}×{size[1]} px: a homography has gone wrong")
    T = np.array([[1.0, 0, -lo[0]], [0, 1.0, -lo[1]], [0, 0, 1.0]])
    W, Hh = int(size[0]), int(size[1])
    c = next(iter(chans))
    acc = np.zeros((Hh, W, c), np.float32)
    wsum = np.zeros((Hh, W), np.float32)
    transforms_out = []
    for im, H in zip(images, to_ref, strict=True):  # loop over images
        h, w = im.shape[:2]
        M = T @ H
        transforms_out.append(M / M[2, 2])
        # feathering weight: distance to the outside of the image (1 on the border pixels)
        inside = np.zeros((h + 2, w + 2), np.uint8)
        inside[1:-1, 1:-1] = 1
        feather = cv2.distanceTransform(inside, cv2.DIST_L2, 3)[1:-1, 1:-1].astype(np.float32)
        wgt = cv2.warpPerspective(feather, M, (W, Hh), flags=cv2.INTER_LINEAR)
        warped = cv2.warpPerspective(im, M, (W, Hh), flags=cv2.INTER_LINEAR).astype(np.float32)
        acc += warped.reshape(Hh, W, c) * wgt[..., None]
        wsum += wgt
    coverage = wsum > 0
    out = np.zeros_like(acc)
    out[coverage] = acc[coverage] / wsum[coverage, None]
    image = np.clip(out + 0.5, 0, 255).astype(np.uint8)
    if c == 1:
        image = image[..., 0]
    return Mosaic(image, coverage, transforms_out, inliers, regs)
