"""aiip.binary and aiip.blobs: correction of masks and fire blobs with C_o (§3.1, §3.2)."""

from __future__ import annotations

import numpy as np
import pytest

from aiip.binary import Correction, binary_correction, confirm_regions, remove_small
from aiip.blobs import extract_blobs


def test_correction_removes_isolated_and_fills_holes() -> None:
    m = np.zeros((20, 20), bool)
    m[5:12, 5:12] = True
    m[8, 8] = False  # a hole
    m[2, 17] = True  # isolated pixel
    out = binary_correction(m)
    assert out[8, 8] and not out[2, 17]
    assert out[5:12, 5:12].all()
    assert not binary_correction(np.zeros((3, 3), bool)).any()
    full = np.ones((6, 7), bool)
    assert binary_correction(full).all()


def test_correction_accepts_uint8_and_rejects_bad_input() -> None:
    m = np.zeros((10, 10), np.uint8)
    m[2:6, 2:6] = 255
    assert binary_correction(m, Correction(closing=0)).sum() == 16
    with pytest.raises(ValueError, match="mask: expected a non-empty 2-D array"):
        binary_correction(np.zeros((4, 4, 3), bool))
    with pytest.raises(ValueError, match="Correction"):
        Correction(min_neighbors=9)


def test_confirmation_and_min_area() -> None:
    m = np.zeros((20, 20), bool)
    m[1:4, 1:4] = True  # 9 px, no core
    m[10:15, 10:15] = True  # 25 px, with core
    core = np.zeros_like(m)
    core[12, 12:15] = True
    out = confirm_regions(m, core, min_area=4, core_min=3)
    assert out[10:15, 10:15].all() and not out[1:4, 1:4].any()
    assert remove_small(m, 10).sum() == 25
    assert confirm_regions(m, None, min_area=1).sum() == 34


def test_blob_moments_against_direct_computation() -> None:
    rng = np.random.default_rng(0)
    m = np.zeros((40, 50), bool)
    m[5:15, 3:30] = rng.random((10, 27)) > 0.2
    m[25:35, 35:45] = True
    blobs = extract_blobs(m, connectivity=8, min_area=20)
    assert blobs[0].area >= blobs[-1].area
    for b in blobs:
        u0, v0, w, h = b.bbox
        vs, us = np.nonzero(m[v0 : v0 + h, u0 : u0 + w])
        pts = np.stack([us + u0, vs + v0], 1).astype(float)
        # regions inside one bbox are the only ones here (well-separated test blobs)
        np.testing.assert_allclose(b.centroid, pts.mean(0), atol=1e-9)
        cov = np.cov(pts.T, bias=True) + np.eye(2) / 12
        np.testing.assert_allclose(b.covariance, cov, atol=1e-9)
        assert np.all(np.linalg.eigvalsh(b.covariance) > 0)


def test_blob_edge_cases() -> None:
    assert extract_blobs(np.zeros((5, 5), bool)) == []
    one = np.zeros((5, 5), bool)
    one[2, 3] = True
    (b,) = extract_blobs(one)
    assert b.area == 1 and b.centroid.tolist() == [3.0, 2.0]
    np.testing.assert_allclose(b.covariance, np.eye(2) / 12)
    (full,) = extract_blobs(np.ones((4, 6), bool))
    assert full.area == 24
    with pytest.raises(ValueError, match="connectivity"):
        extract_blobs(one, connectivity=6)
    with pytest.raises(ValueError, match="mask: shape"):
        from aiip._checks import check_mask

        check_mask(one, (4, 4))


def test_bounding_box_shortcut_equals_whole_frame_processing() -> None:
    from aiip.binary import correct_and_confirm

    rng = np.random.default_rng(7)
    for trial in range(40):
        h, w = rng.integers(5, 60, size=2)
        raw = np.zeros((h, w), bool)
        y, x = rng.integers(0, h), rng.integers(0, w)
        dy, dx = rng.integers(1, 15, size=2)
        raw[y : y + dy, x : x + dx] = rng.random((min(dy, h - y), min(dx, w - x))) > 0.3
        if trial % 5 == 0:
            raw |= rng.random((h, w)) > 0.97  # scattered noise too
        core = raw & (rng.random((h, w)) > 0.5)
        for params in (Correction(), Correction(closing=5), Correction(closing=0)):
            whole = confirm_regions(binary_correction(raw, params), core, min_area=4, core_min=3)
            np.testing.assert_array_equal(
                correct_and_confirm(raw, core, params, min_area=4, core_min=3), whole
            )
    assert not correct_and_confirm(np.zeros((1, 1), bool), None).any()
