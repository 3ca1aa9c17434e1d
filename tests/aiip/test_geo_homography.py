"""aiip.homography: LMedS + Fair on synthetic pairs with 40 % outliers."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from aiip.homography import (
    apply_h,
    corner_error,
    fair_refine,
    find_homography,
    robust_sigma,
    transfer_errors,
)

W, H_ = 640, 480


def _random_h(rng: np.random.Generator) -> np.ndarray:
    src = np.array([[0, 0], [W, 0], [W, H_], [0, H_]], dtype=np.float32)
    dst = (src + rng.uniform(-60, 60, (4, 2))).astype(np.float32)
    return cv2.getPerspectiveTransform(src, dst)


def _pairs(n_cases: int, outliers: float, noise: float = 1.0, n: int = 200, seed: int = 0):
    rng = np.random.default_rng(seed)
    for _ in range(n_cases):
        H = _random_h(rng)
        a = rng.uniform([0, 0], [W, H_], (n, 2))
        b = apply_h(H, a) + rng.normal(0, noise, (n, 2))
        out = rng.random(n) < outliers
        b[out] = rng.uniform([0, 0], [W, H_], (int(out.sum()), 2))
        yield a, b, H, out


def test_40_percent_outliers_median_corner_error_below_half_a_pixel() -> None:
    fair, lmeds = [], []
    for k, (a, b, H, out) in enumerate(_pairs(40, 0.4)):
        res = find_homography(a, b, "lmeds+fair", seed=k)
        fair.append(corner_error(res.H, H, W, H_))
        lmeds.append(corner_error(find_homography(a, b, "lmeds", seed=k).H, H, W, H_))
        # the inlier mask finds the true inliers
        assert (res.inliers & out).sum() <= 2
        assert (res.inliers | out).mean() > 0.97
    assert np.median(fair) <= 0.5
    # as accurate as OpenCV's LMedS alone under pure Gaussian noise, where least squares on the
    # inliers is already optimal (Fair is 95 % efficient there: a tie within 2 %) ...
    assert np.median(fair) <= 1.02 * np.median(lmeds)
    assert np.mean(fair) <= 1.02 * np.mean(lmeds)


def test_fair_beats_lmeds_alone_when_inlier_noise_has_heavy_tails() -> None:
    # ... and better when a fifth of the inliers are badly localized (real corner matches)
    rng = np.random.default_rng(1)
    fair, lmeds = [], []
    for k in range(40):
        H = _random_h(rng)
        a = rng.uniform([0, 0], [W, H_], (200, 2))
        scale = np.where(rng.random(200) < 0.2, 4.0, 0.7)[:, None]
        b = apply_h(H, a) + rng.normal(0, 1, (200, 2)) * scale
        out = rng.random(200) < 0.4
        b[out] = rng.uniform([0, 0], [W, H_], (int(out.sum()), 2))
        fair.append(corner_error(find_homography(a, b, seed=k).H, H, W, H_))
        lmeds.append(corner_error(find_homography(a, b, "lmeds", seed=k).H, H, W, H_))
    assert np.median(fair) < 0.85 * np.median(lmeds)


def test_fair_over_all_matches_does_not_reject_outliers() -> None:
    # why the refinement starts from LMedS's inliers: over all matches it is pulled away
    a, b, H, _ = next(_pairs(1, 0.4, seed=3))
    res = find_homography(a, b, "lmeds", seed=0)
    sigma = robust_sigma(transfer_errors(res.H, a, b))
    all_fair = fair_refine(res.H, a, b, sigma)
    ours = find_homography(a, b, "lmeds+fair", seed=0)
    assert corner_error(all_fair, H, W, H_) > 3 * corner_error(ours.H, H, W, H_)


def test_exact_data_and_large_coordinates_are_recovered() -> None:
    rng = np.random.default_rng(5)
    H = _random_h(rng)
    S = np.diag([8.0, 8.0, 1.0])  # a 5120×3840 image: normalization keeps it conditioned
    Hbig = S @ H @ np.linalg.inv(S)
    a = rng.uniform([0, 0], [W * 8, H_ * 8], (100, 2))
    b = apply_h(Hbig, a)
    res = fair_refine(Hbig @ np.diag([1.001, 0.999, 1.0]), a, b, 1.0)
    assert corner_error(res, Hbig, W * 8, H_ * 8) < 1e-6


@pytest.mark.parametrize("method", ["lmeds", "ransac", "magsac"])
def test_peer_methods_run_and_return_masks(method: str) -> None:
    a, b, H, out = next(_pairs(1, 0.3))
    res = find_homography(a, b, method)
    assert res.H is not None and res.inliers.shape == (200,)
    assert corner_error(res.H, H, W, H_) < 3.0


def test_degenerate_and_bad_inputs() -> None:
    res = find_homography(np.zeros((3, 2)), np.zeros((3, 2)))
    assert res.H is None and res.inliers.shape == (3,)
    with pytest.raises(ValueError, match="differ"):
        find_homography(np.zeros((5, 2)), np.zeros((6, 2)))
    with pytest.raises(ValueError, match="method"):
        find_homography(np.zeros((5, 2)), np.zeros((5, 2)), "svd")
    with pytest.raises(ValueError, match="src"):
        find_homography(np.full((5, 2), np.nan), np.zeros((5, 2)))
