"""aiip.registration: descriptor fallback for wide baselines, checked estimates, honest failure."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from aiip.homography import corner_error, find_homography
from aiip.registration import Checks, assess, descriptor_matches, register_pair
from aiip.stabilize import Stabilizer
from aiip.synthetic_motion import camera_sequence, textured_ground
from deploy import cli
from deploy.commands import match as match_cmd


def _wide_pair(seed: int = 4) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A textured image and a strong perspective view of it (rotation, scale, tilt)."""
    a = textured_ground(640, 480, seed=seed, rgb=True)
    src = np.float32([[0, 0], [639, 0], [639, 479], [0, 479]])
    dst = np.float32([[150, 60], [560, 10], [610, 470], [60, 380]])
    H = cv2.getPerspectiveTransform(src, dst).astype(np.float64)
    b = cv2.warpPerspective(a, H, (640, 480))
    return a, b, H


def test_unrelated_images_fail_with_a_reason_and_no_homography() -> None:
    a = textured_ground(640, 480, seed=1, rgb=True)
    b = textured_ground(640, 480, seed=2, rgb=True)
    reg = register_pair(a, b)
    assert not reg.ok and reg.H is None
    assert "too few inliers" in reg.reason
    assert reg.to_dict()["ok"] is False and reg.to_dict()["H"] is None


def test_four_exact_matches_are_never_a_homography() -> None:
    # the failure: 4 wrong matches fitted exactly ("sigma 0.000")
    rng = np.random.default_rng(0)
    src, dst = rng.uniform(0, 400, (4, 2)), rng.uniform(0, 400, (4, 2))
    res = find_homography(src, dst)
    a = assess(res.H, src, dst, res.inliers, res.sigma, (480, 640), (480, 640))
    assert not a.ok and "too few inliers" in a.reason


def test_wide_baseline_falls_back_to_descriptors_and_is_accurate() -> None:
    a, b, H = _wide_pair()
    cluster = register_pair(a, b, path="cluster")
    auto = register_pair(a, b)
    assert auto.ok and auto.path == "descriptor"
    assert corner_error(auto.H, H, 640, 480) < 1.0
    if cluster.ok:  # the cluster path may pass, but with a worse fit than the one chosen
        assert cluster.assessment.sigma_px > auto.assessment.sigma_px
    s = auto.assessment
    assert s.inliers >= Checks().min_inliers and 0 < s.inlier_ratio <= 1
    assert s.spread > 0.1 and 1 <= s.condition < Checks().max_condition


def test_descriptor_matches_are_mutual_and_unique() -> None:
    a, b, H = _wide_pair(5)
    m = descriptor_matches(a, b)
    assert len(m.src) > 50
    pairs = {(tuple(p), tuple(q)) for p, q in zip(m.src.round(2), m.dst.round(2), strict=True)}
    assert len(pairs) == len(m.src)
    err = np.linalg.norm(cv2.perspectiveTransform(m.src[None], H)[0] - m.dst, axis=1)
    assert np.mean(err < 3) > 0.7


def test_consecutive_frames_keep_the_cluster_path() -> None:
    seq = camera_sequence(3, seed=2, rgb=True)
    reg = register_pair(seq.frames[0], seq.frames[1])
    assert reg.ok and reg.path == "cluster"


def test_match_command_exits_1_on_unrelated_images(tmp_path, capsys) -> None:
    for k, name in ((1, "a.png"), (2, "b.png")):
        cv2.imwrite(str(tmp_path / name), textured_ground(640, 480, seed=k, rgb=True))
    argv = ["match", str(tmp_path / "a.png"), str(tmp_path / "b.png")]
    assert cli.main(argv) == 1
    assert "comets match: too few inliers" in capsys.readouterr().err
    assert cli.main([*argv, "--json"]) == 1
    cap = capsys.readouterr()
    doc = json.loads(cap.out)
    assert doc["ok"] is False and doc["H"] is None and "too few inliers" in doc["reason"]
    assert "too few inliers" in cap.err
    assert cli.main(["mosaic", *argv[1:], "--out", str(tmp_path / "m.png")]) == 1
    assert "1 of 1 consecutive pairs rejected" in capsys.readouterr().err


def test_match_command_defaults_agree_with_the_library() -> None:
    assert match_cmd.MIN_INLIERS == Checks().min_inliers
    assert match_cmd.MIN_INLIER_RATIO == Checks().min_inlier_ratio


def test_stabilizer_rejects_and_counts_a_frame_it_cannot_register() -> None:
    seq = camera_sequence(8, seed=3)
    frames = list(seq.frames)
    frames[4] = textured_ground(frames[0].shape[1], frames[0].shape[0], seed=99)
    stab = Stabilizer()
    infos = [stab.update(f) for f in frames]
    assert stab.rejected >= 1 and not infos[4].ok


@pytest.mark.parametrize("n", [5, 8])
def test_assess_rejects_bunched_inliers(n: int) -> None:
    rng = np.random.default_rng(n)
    src = rng.uniform(100, 104, (40, 2))  # all in a 4x4 px spot
    dst = src + 10.0
    res = find_homography(src, dst)
    a = assess(res.H, src, dst, res.inliers, res.sigma, (480, 640), (480, 640))
    assert not a.ok and "degenerate" in a.reason
