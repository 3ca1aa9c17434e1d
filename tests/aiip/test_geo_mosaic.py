"""aiip.mosaic: overlapping crops of one scene recombine into that scene."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from aiip.mosaic import build_mosaic
from aiip.synthetic_motion import textured_ground


def test_three_overlapping_views_rebuild_the_ground() -> None:
    ground = textured_ground(900, 400, seed=5, rgb=True)
    views, shifts = [], [0, 250, 500]
    for x in shifts:  # 400-px-wide crops with 150 px of overlap, slightly rotated
        M = cv2.getRotationMatrix2D((200.0, 200.0), 2.0 * (x / 250 - 1), 1.0)
        M[0, 2] -= x
        A = np.vstack([M, [0, 0, 1]])
        views.append(cv2.warpAffine(ground, M, (400, 400)))
        assert views[-1].shape == (400, 400, 3)
    mos = build_mosaic(views)
    assert len(mos.inliers) == 2 and min(mos.inliers) > 30
    # the canvas spans the three views: about 900 px wide
    assert 880 <= mos.image.shape[1] <= 940
    # the centre view is the reference; map a ground point through view 2 and compare colours
    M_ref = mos.transforms[1]
    assert np.allclose(M_ref[:2, :2], np.eye(2), atol=1e-9)
    # the mosaic reproduces the ground where covered (up to interpolation)
    x0 = int(round(-mos.transforms[0][0, 2]))  # canvas offset is a translation
    A = np.linalg.inv(np.vstack([cv2.getRotationMatrix2D((200.0, 200.0), 0.0, 1.0), [0, 0, 1]]))
    canvas_to_ground = (A @ np.array([[1, 0, 250.0], [0, 1, 0], [0, 0, 1]])) @ np.linalg.inv(M_ref)
    g = cv2.warpPerspective(ground, np.linalg.inv(canvas_to_ground), mos.image.shape[1::-1])
    inner = cv2.erode(mos.coverage.astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool)
    diff = np.abs(mos.image.astype(int) - g.astype(int))[inner]
    assert np.median(diff) <= 3 and x0 >= 0


def test_mosaic_errors_are_clear() -> None:
    with pytest.raises(ValueError, match="at least one"):
        build_mosaic([])
    a = np.zeros((50, 50, 3), np.uint8)
    b = np.zeros((50, 50), np.uint8)
    with pytest.raises(ValueError, match="channels"):
        build_mosaic([a, b])
    flat = np.full((100, 100, 3), 128, np.uint8)
    with pytest.raises(ValueError, match="overlap"):
        build_mosaic([flat, flat])
    # given transforms skip matching
    mos = build_mosaic([flat, flat], transforms=[np.eye(3), np.eye(3)])
    assert mos.image.shape == (100, 100, 3) and mos.coverage.all()
