"""aiip.matching: the cluster constraint disambiguates candidates and rejects lone matches."""

from __future__ import annotations

import cv2
import numpy as np

from aiip.homography import corner_error, find_homography
from aiip.matching import MatchParams, cluster_filter, match_windows, to_gray, track_windows
from aiip.synthetic_motion import camera_sequence, textured_ground


def _similarity(p: np.ndarray, s: float, th: float, t: np.ndarray) -> np.ndarray:
    R = s * np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    return p @ R.T + t


def test_clusters_pick_the_consistent_candidate_over_the_lowest_residual() -> None:
    rng = np.random.default_rng(0)
    n = 300
    src = rng.uniform(0, 600, (n, 2))
    true = _similarity(src, 1.1, 0.2, np.array([30.0, -12.0]))
    cand = np.stack(
        [
            true + rng.normal(0, 0.5, (n, 2)),
            rng.uniform(0, 600, (n, 2)),
            rng.uniform(0, 600, (n, 2)),
        ],
        axis=1,
    )
    cost = rng.uniform(0, 1, (n, 3))
    decoy_best = rng.random(n) < 0.4  # the residual prefers a wrong window 40 % of the time
    cost[decoy_best, 0] = 2.0
    perm = rng.permuted(np.tile(np.arange(3), (n, 1)), axis=1)  # candidate order is arbitrary
    cand = np.take_along_axis(cand, perm[..., None], axis=1)
    cost = np.take_along_axis(cost, perm, axis=1)
    right = np.argmax(perm == 0, axis=1)
    choice, support = cluster_filter(src, cand, cost)
    picked = choice >= 0
    assert picked.mean() > 0.8  # both primaries decoys: the cluster fails, neighbours may vote
    assert (choice[picked] == right[picked]).mean() > 0.99
    assert (support[picked] >= 1).all()


def test_isolated_matches_in_no_valid_cluster_are_rejected() -> None:
    rng = np.random.default_rng(1)
    src = rng.uniform(0, 400, (120, 2))
    dst = _similarity(src, 1.0, 0.0, np.array([5.0, 5.0]))
    wrong = rng.random(120) < 0.25
    dst[wrong] = rng.uniform(0, 400, (int(wrong.sum()), 2))  # one (bad) candidate each
    choice, _ = cluster_filter(src, dst[:, None, :], np.ones((120, 1)))
    assert (choice[wrong] == -1).mean() > 0.95
    assert (choice[~wrong] == 0).mean() > 0.95


def test_too_few_windows_give_no_match() -> None:
    choice, support = cluster_filter(np.zeros((2, 2)), np.zeros((2, 1, 2)), np.zeros((2, 1)))
    assert (choice == -1).all() and (support == 0).all()


def test_match_windows_recovers_a_known_homography() -> None:
    ground = textured_ground(640, 480, seed=3, rgb=True)
    H = np.array([[1.02, 0.05, -20.0], [-0.04, 0.98, 15.0], [2e-5, -1e-5, 1.0]])
    other = cv2.warpPerspective(ground, H, (640, 480))
    m = match_windows(ground, other)
    assert len(m.src) > 80
    res = find_homography(m.src, m.dst)
    assert corner_error(res.H, H, 640, 480) < 1.0
    assert res.inliers.mean() > 0.9


def test_track_windows_rejects_windows_whose_motion_fits_no_cluster() -> None:
    seq = camera_sequence(2, seed=4, jitter_px=3.0, noise=1.0)
    a, b = seq.frames[0], seq.frames[1].copy()
    # a deforming region (smoke, flames, water): its content is reshuffled between frames
    rng = np.random.default_rng(0)
    blocks = b[100:180, 150:250].reshape(8, 10, 10, 10).swapaxes(1, 2).reshape(80, 10, 10)
    blocks = blocks[rng.permutation(80)].reshape(8, 10, 10, 10).swapaxes(1, 2)
    b[100:180, 150:250] = blocks.reshape(80, 100)
    params = MatchParams(max_corners=300, min_distance=6.0)
    src = cv2.goodFeaturesToTrack(a, 300, 0.01, 6.0).reshape(-1, 2).astype(float)
    dst, ok = track_windows(a, b, src, None, params)
    inside = (src[:, 0] > 160) & (src[:, 0] < 240) & (src[:, 1] > 110) & (src[:, 1] < 170)
    assert inside.sum() >= 3
    assert ok[~inside].mean() > 0.85
    # (a rigidly moving object would form its own valid clusters: LMedS rejects those)
    assert ok[inside].mean() < 0.5


def test_to_gray_checks_the_image() -> None:
    import pytest

    with pytest.raises(ValueError, match="uint8"):
        to_gray(np.zeros((4, 4), np.float32))
    with pytest.raises(ValueError, match="shape"):
        to_gray(np.zeros((4, 4, 2), np.uint8))
