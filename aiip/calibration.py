"""Camera calibration from chessboard images (Zhang 2000, as the paper's §3.2 prescribes).

``cv2.findChessboardCorners`` + ``cv2.cornerSubPix`` on each image, then
``cv2.calibrateCamera`` for ``K`` and the ``(k1, k2, p1, p2, k3)`` distortion of
:mod:`comets_core.frames`. ``comets calibrate IMAGES…`` writes the result as a camera file.
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np

from aiip.matching import to_gray
from comets_core.messages import CameraInfo


class Calibration(NamedTuple):
    camera: CameraInfo
    rms_px: float  # RMS reprojection error over all corners
    used: list[int]  # indices of the images where the board was found


def board_points(pattern: tuple[int, int], square: float) -> np.ndarray:
    """Inner-corner coordinates of the board in its own plane (z = 0), metres, row-major."""
    cols, rows = pattern
    g = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2)
    return np.column_stack([g * square, np.zeros(len(g))]).astype(np.float32)


def calibrate_chessboard(
    images: list[np.ndarray],
    pattern: tuple[int, int] = (9, 6),
    square: float = 0.025,
    kind: str = "visual",
    fit_k3: bool = False,
) -> Calibration:
    """Calibrate from images of a chessboard with ``pattern`` inner corners (cols, rows).

    ``k3`` is held at 0 unless ``fit_k3``: with a handful of boards it otherwise trades off
    against ``k1``/``k2`` and the principal point (OpenCV's advice for non-fisheye lenses).
    """
    if not images:
        raise ValueError("images: none given")
    obj = board_points(pattern, square)
    obj_pts, img_pts, used = [], [], []
    size = None
    for i, im in enumerate(images):  # loop over images
        g = to_gray(im)
        if size is None:
            size = g.shape[::-1]
        elif g.shape[::-1] != size:
            raise ValueError(f"image {i}: size {g.shape[::-1]} differs from {size}")
        found, corners = cv2.findChessboardCorners(
            g, pattern, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
        )
        if not found:
            continue
        corners = cv2.cornerSubPix(
            g,
            corners,
            (5, 5),
            (-1, -1),
            (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-3),
        )
        obj_pts.append(obj)
        img_pts.append(corners)
        used.append(i)
    if len(used) < 3:
        raise ValueError(
            f"chessboard {pattern[0]}×{pattern[1]} found in {len(used)} of {len(images)} images; "
            "need at least 3"
        )
    flags = 0 if fit_k3 else cv2.CALIB_FIX_K3
    rms, K, dist, _, _ = cv2.calibrateCamera(obj_pts, img_pts, size, None, None, flags=flags)
    cam = CameraInfo(kind, int(size[0]), int(size[1]), K, dist.ravel()[:5].astype(np.float64))
    return Calibration(cam, float(rms), used)
