"""Feature matching with cluster constraints (paper §3.3.1; Ferruz & Ollero 2000, Ollero 2004).

Corner features (``cv2.goodFeaturesToTrack``) define image windows. Each window of image A has
a few candidate windows in image B: ranked by grey-level residual when tracking a video
(pyramidal Lucas-Kanade, :func:`track_windows`), or by descriptor distance for a wide-baseline
pair (:func:`match_windows`). A single residual cannot tell repeated texture apart, so
candidates are disambiguated by **clusters**: every window and its nearest neighbours in A form
a cluster whose layout must change by a Euclidean transform plus scale (within tolerances).

For each cluster (all clusters at once, vectorized over clusters × hypotheses × members ×
candidates):

1. the *primary hypothesis* is the member whose best candidate has the lowest residual;
2. each candidate of each other member is a *secondary hypothesis*; the two pairs fix the
   similarity transform (scale within ``scale_range``), which predicts where every other member
   must be, with tolerance ``tol_px + tol_rel * distance``;
3. a member is matched by its candidate nearest to the prediction (if within tolerance); the
   hypothesis with the most matched members wins; a cluster is valid with at least
   ``min_cluster`` members.

A match that is not part of at least one valid cluster is rejected, whatever its residual. Each
window takes the candidate voted for by most valid clusters. The surviving matches go to the
homography (:mod:`aiip.homography`) with a high inlier share.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np
from scipy.spatial import cKDTree


@dataclass(frozen=True)
class MatchParams:
    """Tuning of corner detection, candidate search and the cluster constraint."""

    max_corners: int = 500
    quality: float = 0.01
    min_distance: float = 7.0
    candidates: int = 3  # candidate windows per window (wide-baseline mode)
    cluster_size: int = 8  # members per cluster, the window itself included
    min_cluster: int = 4  # matched members that make a cluster valid
    primaries: int = 2  # members tried as the primary hypothesis
    tol_px: float = 3.0
    tol_rel: float = 0.08  # tolerance growing with distance (perspective, model inaccuracy)
    scale_range: tuple[float, float] = (0.5, 2.0)
    lk_window: int = 21
    lk_levels: int = 3
    lk_max_error: float = 30.0
    detect_levels: int = 0  # detect corners this many pyramid levels down (2^-L resolution)


class Matches(NamedTuple):
    """Matched windows: ``src`` in image A, ``dst`` in image B (N, 2), and cluster ``support``
    (how many valid clusters voted for the match)."""

    src: np.ndarray
    dst: np.ndarray
    support: np.ndarray


def to_gray(image: np.ndarray) -> np.ndarray:
    """``uint8`` grey image from an RGB ``H×W×3`` or grey ``H×W`` image (project convention)."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise ValueError(f"image: expected uint8, got {img.dtype}")
    if img.ndim == 2:
        return img
    if img.ndim == 3 and img.shape[2] == 3:
        return cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    raise ValueError(f"image: expected H×W or H×W×3, got shape {img.shape}")


def detect_corners(gray: np.ndarray, params: MatchParams = MatchParams()) -> np.ndarray:
    """Shi-Tomasi corners (the windows' centres), ``(N, 2)`` float64 ``[u, v]``.

    With ``params.detect_levels = L`` the corners are found on the image reduced ``L`` times by
    ``cv2.pyrDown`` (4^L times fewer pixels) and scaled back: LK tracks the window's texture,
    which does not need the corner's exact full-resolution position.
    """
    img, scale = gray, 1.0
    for _ in range(params.detect_levels):
        img, scale = cv2.pyrDown(img), scale * 2.0
    pts = cv2.goodFeaturesToTrack(
        img,
        params.max_corners,
        params.quality,
        params.min_distance / scale,
        blockSize=5 if scale == 1.0 else 3,
    )
    return np.zeros((0, 2)) if pts is None else scale * pts.reshape(-1, 2).astype(np.float64)


def cluster_neighbours(src: np.ndarray, params: MatchParams = MatchParams()) -> np.ndarray:
    """Members of each window's cluster: its ``cluster_size`` nearest windows (self first)."""
    m = min(params.cluster_size, len(src))
    if m < 1:
        return np.zeros((len(src), 0), dtype=np.intp)
    _, nbr = cKDTree(src).query(src, m)
    return np.asarray(nbr, dtype=np.intp).reshape(len(src), m)


def cluster_filter(
    src: np.ndarray,
    cand: np.ndarray,
    cost: np.ndarray,
    params: MatchParams = MatchParams(),
    neighbours: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Choose each window's candidate by the cluster constraint (module docstring).

    Parameters
    ----------
    src
        (N, 2) window positions in image A.
    cand
        (N, K, 2) candidate positions in image B (NaN: no candidate).
    cost
        (N, K) residual of each candidate (lower is better; inf: none).
    neighbours
        (N, M) cluster members from :func:`cluster_neighbours` (computed if None;
        a video keeps its keyframe's clusters, so it passes them once computed).

    Returns
    -------
    choice
        (N,) index of the chosen candidate, -1 where no valid cluster supports any.
    support
        (N,) number of valid clusters voting for the chosen candidate.
    """
    n, k = cost.shape
    choice = np.full(n, -1)
    support = np.zeros(n, dtype=np.int64)
    m = min(params.cluster_size, n)
    if n < max(params.min_cluster, 3) or m < 3:
        return choice, support
    nbr = cluster_neighbours(src, params) if neighbours is None else neighbours
    m = nbr.shape[1]
    if k == 1:
        return _cluster_filter_single(src, cand[:, 0], cost[:, 0], nbr, params)
    A = src[nbr]  # (N, M, 2)
    Bc = cand[nbr]  # (N, M, K, 2)
    Cc = cost[nbr]  # (N, M, K)
    valid_c = np.isfinite(Cc) & np.all(np.isfinite(Bc), axis=-1)
    best_cost = np.where(valid_c, Cc, np.inf).min(axis=2)  # (N, M)
    n_p = min(params.primaries, m)
    prim = np.argsort(best_cost, axis=1)[:, :n_p]  # (N, P) member indices
    rows = np.arange(n)[:, None]
    pk = np.argmin(np.where(valid_c, Cc, np.inf), axis=2)[rows, prim]  # (N, P) best candidate
    Ap = A[rows, prim]  # (N, P, 2)
    Bp = Bc[rows, prim, pk]  # (N, P, 2)
    prim_ok = np.isfinite(best_cost[rows, prim])  # (N, P)

    # secondary hypotheses: every (member, candidate), shape (N, P, M, K)
    dA = A[:, None, :, :] - Ap[:, :, None, :]  # (N, P, M, 2)
    dB = Bc[:, None, :, :, :] - Bp[:, :, None, None, :]  # (N, P, M, K, 2)
    zA = dA[..., 0] + 1j * dA[..., 1]
    zB = dB[..., 0] + 1j * dB[..., 1]
    # NaN candidates (none) propagate through the arithmetic and are masked by valid_c
    with np.errstate(divide="ignore", invalid="ignore"):
        sim = zB / zA[..., None]  # similarity (rotation + scale) as a complex number
        scale = np.abs(sim)
        lo, hi = params.scale_range
        hyp_ok = (
            valid_c[:, None, :, :]
            & prim_ok[:, :, None, None]
            & (np.abs(zA)[..., None] > 1e-6)
            & (scale >= lo)
            & (scale <= hi)
        )
        # predictions of every member j under each hypothesis: (N, P, M_hyp, K, M_j)
        zBp = Bp[..., 0] + 1j * Bp[..., 1]
        pred = zBp[:, :, None, None, None] + sim[..., None] * zA[:, :, None, None, :]
        zC = Bc[..., 0] + 1j * Bc[..., 1]  # (N, M, K)
        # distance of each member's candidates to its prediction: (N, P, Mh, K, Mj, Kj)
        dist = np.abs(zC[:, None, None, None, :, :] - pred[..., None])
        dist = np.where(valid_c[:, None, None, None, :, :], dist, np.inf)
        tol = (
            params.tol_px
            + params.tol_rel
            * np.abs(zA)[:, :, None, None, :]
            * np.where(np.isfinite(scale), scale, 1.0)[..., None]
        )
        kj = np.argmin(dist, axis=-1)  # (N, P, Mh, K, Mj)
        dmin = np.take_along_axis(dist, kj[..., None], axis=-1)[..., 0]
        member_ok = (dmin <= tol) & hyp_ok[..., None]
        count = member_ok.sum(axis=-1)  # (N, P, Mh, K)
        flat = count.reshape(n, -1)
        best = np.argmax(flat, axis=1)
        best_count = flat[np.arange(n), best]
        valid = best_count >= params.min_cluster
    if not valid.any():
        return choice, support
    ok = member_ok.reshape(n, -1, m)[np.arange(n), best]  # (N, Mj)
    kk = kj.reshape(n, -1, m)[np.arange(n), best]  # (N, Mj)
    ok &= valid[:, None]
    # votes: (window, candidate) pairs of valid clusters
    votes = np.zeros((n, k), dtype=np.int64)
    np.add.at(votes, (nbr[ok], kk[ok]), 1)
    choice = np.where(votes.max(axis=1) > 0, np.argmax(votes, axis=1), -1)
    support = votes.max(axis=1)
    return choice, support


def _cluster_filter_single(
    src: np.ndarray, dst: np.ndarray, cost: np.ndarray, nbr: np.ndarray, params: MatchParams
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`cluster_filter` with one candidate per window (tracking): the same hypotheses
    without the candidate axes, which is most of the per-frame cost in a video."""
    n, m = nbr.shape
    zs = src[:, 0] + 1j * src[:, 1]
    zd = np.where(np.isfinite(cost), dst[:, 0] + 1j * dst[:, 1], np.nan)
    A, B, C = zs[nbr], zd[nbr], np.where(np.isfinite(cost), cost, np.inf)[nbr]  # (N, M)
    n_p = min(params.primaries, m)
    prim = np.argsort(C, axis=1)[:, :n_p]  # (N, P)
    rows = np.arange(n)[:, None]
    Ap, Bp = A[rows, prim], B[rows, prim]  # (N, P)
    zA = A[:, None, :] - Ap[:, :, None]  # (N, P, M)
    zB = B[:, None, :] - Bp[:, :, None]
    lo, hi = params.scale_range
    with np.errstate(divide="ignore", invalid="ignore"):
        sim = zB / zA  # hypothesis of each secondary member (N, P, Ms)
        scale = np.abs(sim)
        hyp_ok = (scale >= lo) & (scale <= hi)  # False for NaN (no candidate) and self
        # prediction of member j under hypothesis s: Bp + sim_s * (A_j - Ap)  (N, P, Ms, Mj)
        err = np.abs(zB[:, :, None, :] - sim[..., None] * zA[:, :, None, :])
        tol = params.tol_px + params.tol_rel * np.abs(zA)[:, :, None, :] * scale[..., None]
        member_ok = (err <= tol) & hyp_ok[..., None]
    count = member_ok.sum(axis=-1).reshape(n, -1)  # (N, P*Ms)
    best = np.argmax(count, axis=1)
    valid = count[np.arange(n), best] >= params.min_cluster
    ok = member_ok.reshape(n, -1, m)[np.arange(n), best] & valid[:, None]  # (N, Mj)
    votes = np.bincount(nbr[ok], minlength=n)
    return np.where(votes > 0, 0, -1), votes


def match_windows(
    image_a: np.ndarray, image_b: np.ndarray, params: MatchParams = MatchParams()
) -> Matches:
    """Match two images of possibly large relative motion (``comets match``, mosaics).

    Candidates of each window are the ``params.candidates`` windows of B nearest in ORB
    descriptor distance (oriented BRIEF computed on the corner windows), the residual being
    that distance; the cluster constraint picks among them.
    """
    ga, gb = to_gray(image_a), to_gray(image_b)
    orb = cv2.ORB_create(edgeThreshold=15, patchSize=31)
    kp_a = [cv2.KeyPoint(float(u), float(v), 31) for u, v in detect_corners(ga, params)]
    kp_b = [cv2.KeyPoint(float(u), float(v), 31) for u, v in detect_corners(gb, params)]
    kp_a, da = orb.compute(ga, kp_a)
    kp_b, db = orb.compute(gb, kp_b)
    empty = Matches(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, dtype=np.int64))
    if da is None or db is None or len(kp_a) < params.min_cluster or len(kp_b) < 2:
        return empty
    src = np.array([k.pt for k in kp_a], dtype=np.float64)
    pts_b = np.array([k.pt for k in kp_b], dtype=np.float64)
    k = min(params.candidates, len(kp_b))
    knn = cv2.BFMatcher(cv2.NORM_HAMMING).knnMatch(da, db, k=k)
    cand = np.full((len(kp_a), k, 2), np.nan)
    cost = np.full((len(kp_a), k), np.inf)
    for i, row in enumerate(knn):  # one short list per window (OpenCV's return type)
        for j, mt in enumerate(row):
            cand[i, j] = pts_b[mt.trainIdx]
            cost[i, j] = mt.distance
    choice, support = cluster_filter(src, cand, cost, params)
    keep = choice >= 0
    return Matches(src[keep], cand[keep, choice[keep]], support[keep])


def track_windows(
    gray_a: np.ndarray,
    gray_b: np.ndarray,
    src: np.ndarray,
    guess: np.ndarray | None = None,
    params: MatchParams = MatchParams(),
    neighbours: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Track windows ``src`` of A into B (video, small motion): pyramidal LK proposes each
    window's candidate (its residual the LK error), the cluster constraint validates it.

    ``guess`` (N, 2) are predicted positions in B (e.g. from the last homography), used as LK's
    initial flow. Returns ``(dst (N, 2), ok (N,))``.
    """
    p0 = np.ascontiguousarray(src, dtype=np.float32).reshape(-1, 1, 2)
    flags = 0
    p1 = None
    if guess is not None:
        p1 = np.ascontiguousarray(guess, dtype=np.float32).reshape(-1, 1, 2)
        flags = cv2.OPTFLOW_USE_INITIAL_FLOW
    if p0.shape[0] == 0:
        return np.zeros((0, 2)), np.zeros(0, dtype=bool)
    p1, status, err = cv2.calcOpticalFlowPyrLK(
        gray_a,
        gray_b,
        p0,
        p1,
        winSize=(params.lk_window, params.lk_window),
        maxLevel=params.lk_levels,
        flags=flags,
        criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 0.03),
    )
    dst = p1.reshape(-1, 2).astype(np.float64)
    tracked = status.ravel() == 1
    # OpenCV leaves the error of a lost point unset (it may hold a signalling NaN): read only
    # the tracked ones
    e = np.full(tracked.shape, np.inf)
    e[tracked] = err.ravel()[tracked]
    good = tracked & (e < params.lk_max_error)
    cand = np.where(good[:, None], dst, np.nan)[:, None, :]
    cost = np.where(good, e, np.inf)[:, None]
    choice, _ = cluster_filter(np.asarray(src, dtype=np.float64), cand, cost, params, neighbours)
    return dst, choice >= 0
