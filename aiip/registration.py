"""Image registration that knows when it failed: matches → LMedS + Fair → checked H (§3.3).

Two sources of matches feed the same estimator (:func:`aiip.homography.find_homography`):

* ``"cluster"``: the paper's corner windows with the cluster constraint
  (:func:`aiip.matching.match_windows`), right for consecutive frames and moderate motion;
* ``"descriptor"``: SIFT keypoints and descriptors (OpenCV), Lowe's ratio test and a mutual
  (A→B and B→A) best-match check (:func:`descriptor_matches`), for wide baselines where the
  corner windows' fixed scale and the cluster's similarity tolerance no longer hold.

``path="auto"`` runs the cluster path and falls back to the descriptor path when the cluster
estimate does not pass the checks (too few or too few consistent matches) or its inliers are
inconsistent (robust residual σ above ``Checks.max_cluster_sigma``); of the passing estimates
the one with the smaller σ wins.

Every estimate is assessed (:func:`assess`): inlier count, inlier ratio (inliers / matches),
the inliers' spread (area of their convex hull over the image area, in both images) and the
conditioning of H (ratio of the largest to the smallest singular value of H in
Hartley-normalized coordinates; a near-singular H folds the image). Below the minimums of
:class:`Checks` (documented in docs/geometry.md) the result has ``ok=False``, ``H=None`` and a
one-line ``reason``: never a homography fitted to four wrong matches.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import NamedTuple

import cv2
import numpy as np

from aiip.homography import find_homography, hartley_normalization
from aiip.matching import Matches, MatchParams, match_windows, to_gray

__all__ = [
    "Assessment",
    "Checks",
    "Registration",
    "assess",
    "descriptor_matches",
    "register_pair",
]

PATHS = ("auto", "cluster", "descriptor")


@dataclass(frozen=True)
class Checks:
    """Minimums an estimated homography must meet to be used (docs/geometry.md).

    Attributes
    ----------
    min_inliers : int
        Inlier matches. Eight unknowns need four points; a dozen on top leaves the fit
        over-determined enough that a random consistent set of wrong matches is unlikely.
    min_inlier_ratio : float
        Inliers / matches. Unrelated images still give matches, a few of which LMedS can fit.
    min_spread : float
        Area of the inliers' convex hull / image area (the smaller of both images'): inliers
        bunched in one spot fix H only there.
    max_condition : float
        Largest / smallest singular value of H in normalized coordinates.
    """

    min_inliers: int = 16
    min_inlier_ratio: float = 0.25
    min_spread: float = 0.02
    max_condition: float = 1e3
    #: "auto" keeps the cluster path's estimate only when its robust residual σ (px) is at
    #: most this; above, the inliers disagree with one plane and the descriptor path is tried
    max_cluster_sigma: float = 1.0


class Assessment(NamedTuple):
    """The figures an estimate is judged by, whether it passed, and why not."""

    ok: bool
    reason: str
    matches: int
    inliers: int
    inlier_ratio: float
    spread: float
    condition: float
    sigma_px: float


class Registration(NamedTuple):
    """A checked homography A pixels → B pixels (``H`` None when ``ok`` is False)."""

    H: np.ndarray | None
    ok: bool
    reason: str
    path: str  # "cluster" or "descriptor": where the matches came from
    assessment: Assessment
    src: np.ndarray  # the matches used (N, 2) in A and B
    dst: np.ndarray
    inliers: np.ndarray  # (N,) bool

    def to_dict(self) -> dict:
        """JSON-ready summary (``"ok"``, ``"reason"``, ``"H"``, the figures)."""
        a = self.assessment._asdict()
        return {
            "ok": self.ok,
            "reason": self.reason,
            "H": None if self.H is None else self.H.tolist(),
            "path": self.path,
            **{
                k: (None if isinstance(v, float) and not np.isfinite(v) else v)
                for k, v in a.items()
                if k not in ("ok", "reason")
            },
        }


def _hull_fraction(p: np.ndarray, shape: tuple[int, int]) -> float:
    if len(p) < 3:
        return 0.0
    hull = cv2.convexHull(np.ascontiguousarray(p, np.float32))
    return float(cv2.contourArea(hull)) / float(shape[0] * shape[1])


def condition_number(H: np.ndarray, src: np.ndarray, dst: np.ndarray) -> float:
    """Largest / smallest singular value of ``H`` in Hartley-normalized coordinates of the
    matches (pixel units would make any H look ill-conditioned through its translation)."""
    T1, T2 = hartley_normalization(src), hartley_normalization(dst)
    Hn = T2 @ H @ np.linalg.inv(T1)
    s = np.linalg.svd(Hn, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


def assess(
    H: np.ndarray | None,
    src: np.ndarray,
    dst: np.ndarray,
    inliers: np.ndarray,
    sigma: float,
    shape_a: tuple[int, int],
    shape_b: tuple[int, int],
    checks: Checks = Checks(),
) -> Assessment:
    """Judge one estimate against ``checks`` (module notes); ``reason`` names the first failure."""
    n = int(len(src))
    inl = np.asarray(inliers, bool)
    k = int(inl.sum()) if H is not None else 0
    ratio = k / n if n else 0.0
    if H is None or k < 4:
        return Assessment(
            False,
            f"too few inliers ({k} of {n} matches)",
            n,
            k,
            ratio,
            0.0,
            float("inf"),
            float("nan"),
        )
    spread = min(_hull_fraction(src[inl], shape_a), _hull_fraction(dst[inl], shape_b))
    cond = condition_number(H, src[inl], dst[inl])
    reason = ""
    if k < checks.min_inliers:
        reason = f"too few inliers ({k} of {n} matches, need {checks.min_inliers})"
    elif ratio < checks.min_inlier_ratio:
        reason = (
            f"too few inliers: {k} of {n} matches is {100 * ratio:.0f} % "
            f"(need {100 * checks.min_inlier_ratio:.0f} %)"
        )
    elif spread < checks.min_spread:
        reason = (
            f"degenerate: inliers cover {100 * spread:.2f} % of the image "
            f"(need {100 * checks.min_spread:.0f} %)"
        )
    elif not np.isfinite(cond) or cond > checks.max_condition:
        reason = f"degenerate: homography condition number {cond:.3g} > {checks.max_condition:g}"
    return Assessment(not reason, reason, n, k, ratio, spread, cond, float(sigma))


def descriptor_matches(
    image_a: np.ndarray,
    image_b: np.ndarray,
    *,
    max_features: int = 2000,
    ratio: float = 0.8,
    mutual: bool = True,
) -> Matches:
    """SIFT matches of two images: Lowe's ratio test (best / second-best distance < ``ratio``)
    in both directions and, with ``mutual``, only pairs that are each other's best match.

    ``support`` holds 1 for every match (no cluster votes on this path).
    """
    ga, gb = to_gray(image_a), to_gray(image_b)
    sift = cv2.SIFT_create(nfeatures=max_features)
    kp_a, da = sift.detectAndCompute(ga, None)
    kp_b, db = sift.detectAndCompute(gb, None)
    empty = Matches(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, dtype=np.int64))
    if da is None or db is None or len(kp_a) < 2 or len(kp_b) < 2:
        return empty
    bf = cv2.BFMatcher(cv2.NORM_L2)

    def best(d1: np.ndarray, d2: np.ndarray) -> np.ndarray:
        """Index into d2 of each d1 row's match passing the ratio test, -1 otherwise."""
        out = np.full(len(d1), -1, np.int64)
        for row in bf.knnMatch(d1, d2, k=2):  # OpenCV returns a list of short lists
            if len(row) == 2 and row[0].distance < ratio * row[1].distance:
                out[row[0].queryIdx] = row[0].trainIdx
        return out

    ab = best(da, db)
    keep = ab >= 0
    if mutual:
        ba = best(db, da)
        idx = np.flatnonzero(keep)
        keep[idx] = ba[ab[idx]] == idx
    ia = np.flatnonzero(keep)
    pa = np.array([kp_a[i].pt for i in ia], np.float64).reshape(-1, 2)
    pb = np.array([kp_b[ab[i]].pt for i in ia], np.float64).reshape(-1, 2)
    # keypoints at the same place (several orientations) would be duplicate matches
    _, first = np.unique(np.round(np.hstack([pa, pb]), 2), axis=0, return_index=True)
    first.sort()
    return Matches(pa[first], pb[first], np.ones(len(first), np.int64))


def _estimate(
    m: Matches,
    path: str,
    shapes: tuple[tuple[int, int], tuple[int, int]],
    method: str,
    checks: Checks,
    seed: int,
) -> Registration:
    res = find_homography(m.src, m.dst, method, seed=seed)
    a = assess(res.H, m.src, m.dst, res.inliers, res.sigma, shapes[0], shapes[1], checks)
    H = res.H if a.ok else None
    return Registration(H, a.ok, a.reason, path, a, m.src, m.dst, np.asarray(res.inliers, bool))


def register_pair(
    image_a: np.ndarray,
    image_b: np.ndarray,
    *,
    path: str = "auto",
    method: str = "lmeds+fair",
    params: MatchParams | None = None,
    checks: Checks = Checks(),
    seed: int = 0,
) -> Registration:
    """Match two images and estimate the checked homography A → B (module notes).

    Returns a :class:`Registration`; when no path passes the checks, ``ok`` is False, ``H`` is
    None and ``reason`` says why (of the last path tried, or the better failing one).
    """
    if path not in PATHS:
        raise ValueError(f"path: {path!r} not one of {', '.join(PATHS)}")
    shapes = (to_gray(image_a).shape[:2], to_gray(image_b).shape[:2])
    tried = []
    if path in ("auto", "cluster"):
        m = match_windows(image_a, image_b, params or MatchParams())
        tried.append(_estimate(m, "cluster", shapes, method, checks, seed))
        first = tried[-1]
        if path == "auto" and first.ok and first.assessment.sigma_px <= checks.max_cluster_sigma:
            return first
    if path in ("auto", "descriptor"):
        m = descriptor_matches(image_a, image_b)
        tried.append(_estimate(m, "descriptor", shapes, method, checks, seed))
    passed = [r for r in tried if r.ok]
    if passed:
        return min(passed, key=lambda r: r.assessment.sigma_px)
    return max(tried, key=lambda r: r.assessment.inliers)


def checks_dict(checks: Checks) -> dict:
    """The minimums as a plain dict (for JSON output)."""
    return asdict(checks)
