"""Homography estimator comparison (docs/geometry.md): LMedS, LMedS + Fair, RANSAC, MAGSAC.

``python -m benchmarks.homography_table [IMG_A IMG_B H_TRUE]`` prints a Markdown table of the
median corner error (px) on synthetic pairs (640×480, 40 % outliers, σ = 1 px, plus a
heavy-tailed variant) and, given a real pair with its ground-truth homography (e.g. the
Oxford graffiti pair with ``H1to2p``), on matches from the cluster matcher and from SIFT with
Lowe's ratio test.
"""

from __future__ import annotations

import sys

import cv2
import numpy as np

from aiip.homography import apply_h, corner_error, find_homography, transfer_errors
from aiip.matching import MatchParams, match_windows

METHODS = (("lmeds", "LMedS (cv2)"), ("lmeds+fair", "LMedS + Fair"), ("ransac", "RANSAC 3 px"))
METHODS += (("magsac", "USAC_MAGSAC"),)


def synthetic(n_cases: int = 100, heavy: bool = False) -> dict[str, float]:
    rng = np.random.default_rng(0)
    errs: dict[str, list[float]] = {m: [] for m, _ in METHODS}
    for k in range(n_cases):
        src4 = np.array([[0, 0], [640, 0], [640, 480], [0, 480]], dtype=np.float32)
        dst4 = (src4 + rng.uniform(-60, 60, (4, 2))).astype(np.float32)
        H = cv2.getPerspectiveTransform(src4, dst4)
        a = rng.uniform([0, 0], [640, 480], (200, 2))
        scale = np.where(rng.random(200) < 0.2, 4.0, 0.7)[:, None] if heavy else 1.0
        b = apply_h(H, a) + rng.normal(0, 1.0, (200, 2)) * scale
        out = rng.random(200) < 0.4
        b[out] = rng.uniform([0, 0], [640, 480], (int(out.sum()), 2))
        for m, _ in METHODS:
            errs[m].append(corner_error(find_homography(a, b, m, seed=k).H, H, 640, 480))
    return {m: float(np.median(v)) for m, v in errs.items()}


def real_pair(path_a: str, path_b: str, path_h: str) -> list[tuple[str, float, dict[str, float]]]:
    a = cv2.cvtColor(cv2.imread(path_a), cv2.COLOR_BGR2RGB)
    b = cv2.cvtColor(cv2.imread(path_b), cv2.COLOR_BGR2RGB)
    H = np.loadtxt(path_h)
    h, w = a.shape[:2]
    sets = []
    m = match_windows(a, b, MatchParams(max_corners=1000))
    sets.append(("cluster matcher", m.src, m.dst))
    sift = cv2.SIFT_create(4000)
    ka, da = sift.detectAndCompute(cv2.cvtColor(a, cv2.COLOR_RGB2GRAY), None)
    kb, db = sift.detectAndCompute(cv2.cvtColor(b, cv2.COLOR_RGB2GRAY), None)
    knn = cv2.BFMatcher(cv2.NORM_L2).knnMatch(da, db, k=2)
    good = [x[0] for x in knn if len(x) == 2 and x[0].distance < 0.8 * x[1].distance]
    src = np.float64([ka[g.queryIdx].pt for g in good])
    dst = np.float64([kb[g.trainIdx].pt for g in good])
    sets.append(("SIFT + ratio test", src, dst))
    rows = []
    for name, s, d in sets:
        share = float((transfer_errors(H, s, d) < 3.0).mean())
        errs = {m: corner_error(find_homography(s, d, m).H, H, w, h) for m, _ in METHODS}
        rows.append(
            (f"{name} ({len(s)} matches, {100 * share:.0f} % true inliers), {w}×{h}", share, errs)
        )
    return rows


def main(argv: list[str]) -> int:
    head = "| data | " + " | ".join(label for _, label in METHODS) + " |"
    print(head)
    print("|" + "---|" * (len(METHODS) + 1))
    for heavy in (False, True):
        e = synthetic(heavy=heavy)
        label = "synthetic 640×480, 40 % outliers, " + (
            "heavy-tailed noise" if heavy else "σ = 1 px"
        )
        print(f"| {label} | " + " | ".join(f"{e[m]:.3f}" for m, _ in METHODS) + " |")
    if len(argv) == 3:
        for label, _, e in real_pair(*argv):
            print(f"| {label} | " + " | ".join(f"{e[m]:.3f}" for m, _ in METHODS) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
