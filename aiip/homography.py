"""Robust homography: LMedS refined by the Fair M-estimator (paper §3.3.2; Zhang 1995/1996).

``x_j ~ H x_i`` between two images of a plane (or of a rotating camera). The paper estimates H
with LMedS and refines it with the Fair M-estimator. Two points the paper leaves open are
settled here (docs/geometry.md):

* A Fair IRLS over *all* matches does not reject outliers (the Fair weight
  ``1 / (1 + |r| / c)`` never reaches zero, so gross outliers still pull the solution; on the
  real graffiti pair 1→3 it raised the corner error from 3.2 to 7.9 px). The refinement starts
  from LMedS's estimate and runs **on LMedS's inliers only** (transfer error below 2 robust σ
  of the LMedS fit).
* The iterations run in **Hartley-normalized coordinates** (centroid at the origin, mean
  distance √2), where the Gauss-Newton normal equations are well conditioned.

The Fair ρ(x) = c²(|x|/c − log(1 + |x|/c)) with ``c = 1.3998`` (95 % efficiency under Gaussian
noise) of the residual scaled by the robust σ; IRLS weights ``w = 1 / (1 + |r| / (c σ))``, each
step a weighted Gauss-Newton update of the 8 parameters of H (``h33 = 1``) on the transfer error
in the second image.
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np

FAIR_C = 1.3998
METHODS = ("lmeds+fair", "lmeds", "ransac", "magsac")


class HomographyResult(NamedTuple):
    """``H`` (3×3, maps image-A pixels to image-B pixels, ``H[2, 2] = 1``) and the inlier mask;
    ``sigma`` is the robust residual scale (px). ``H`` is None when estimation failed."""

    H: np.ndarray | None
    inliers: np.ndarray
    sigma: float


def _points(p: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(p, dtype=np.float64).reshape(-1, 2) if np.size(p) else np.zeros((0, 2))
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: contains NaN or infinity")
    return a


def hartley_normalization(p: np.ndarray) -> np.ndarray:
    """3×3 similarity taking ``p`` (N, 2) to zero centroid and mean distance √2."""
    c = p.mean(axis=0)
    d = np.sqrt(((p - c) ** 2).sum(axis=1)).mean()
    s = np.sqrt(2.0) / d if d > 0 else 1.0
    return np.array([[s, 0.0, -s * c[0]], [0.0, s, -s * c[1]], [0.0, 0.0, 1.0]])


def apply_h(H: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Map points ``p`` (N, 2) by the homography ``H``."""
    q = p @ H[:, :2].T + H[:, 2]
    return q[:, :2] / q[:, 2:3]


def transfer_errors(H: np.ndarray, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Euclidean transfer error ``|H src - dst|`` (px) per match."""
    return np.linalg.norm(apply_h(H, src) - dst, axis=1)


def corner_error(H_est: np.ndarray, H_true: np.ndarray, width: int, height: int) -> float:
    """Mean distance (px) between the image corners mapped by the estimate and by the truth."""
    corners = np.array([[0, 0], [width - 1, 0], [width - 1, height - 1], [0, height - 1.0]])
    return float(
        np.mean(np.linalg.norm(apply_h(H_est, corners) - apply_h(H_true, corners), axis=1))
    )


def robust_sigma(residuals: np.ndarray, n_params: int = 8) -> float:
    """Rousseeuw's LMedS scale ``1.4826 (1 + 5 / (n - p)) sqrt(median r²)``."""
    n = residuals.size
    return float(1.4826 * (1.0 + 5.0 / max(n - n_params, 1)) * np.sqrt(np.median(residuals**2)))


def fair_refine(
    H0: np.ndarray,
    src: np.ndarray,
    dst: np.ndarray,
    sigma: float,
    *,
    c: float = FAIR_C,
    iterations: int = 10,
) -> np.ndarray:
    """Fair M-estimator IRLS of H from ``H0`` on the given matches, in normalized coordinates.

    Minimizes ``Σ ρ_Fair(|H src_i - dst_i| / σ)``: each iteration recomputes the weights
    ``1 / (1 + |r_i| / (c σ))`` and takes one weighted Gauss-Newton step on ``h`` (8 unknowns).
    """
    T1, T2 = hartley_normalization(src), hartley_normalization(dst)
    s2 = T2[0, 0]
    a = src @ T1[:2, :2].T + T1[:2, 2]
    b = dst @ T2[:2, :2].T + T2[:2, 2]
    Hn = T2 @ H0 @ np.linalg.inv(T1)
    Hn = Hn / Hn[2, 2]
    h = Hn.ravel()[:8].copy()
    n = a.shape[0]
    X = np.column_stack([a, np.ones(n)])  # (N, 3) homogeneous normalized source points
    J = np.zeros((2 * n, 8))
    Ju, Jv = J[:n], J[n:]
    sig_n = max(sigma, 1e-6) * s2
    prev, h_prev = np.inf, h.copy()
    for _ in range(iterations):
        den = X[:, :2] @ h[6:8] + 1.0
        u = (X @ h[0:3]) / den
        v = (X @ h[3:6]) / den
        r_uv = np.concatenate([u - b[:, 0], v - b[:, 1]])  # (2N,)
        r = np.sqrt(r_uv[:n] ** 2 + r_uv[n:] ** 2)
        z = r / (c * sig_n)
        wt = 1.0 / (1.0 + z)
        cost = float(np.sum(z - np.log1p(z)))  # the Fair objective (up to (c σ)²)
        if cost > prev:  # the last step did not help: keep the previous estimate
            h = h_prev
            break
        if prev - cost <= 1e-7 * cost:  # converged to 0.1 ppm of the objective
            break
        prev, h_prev = cost, h.copy()
        # Jacobians of (u, v) with respect to h1..h8
        Xw = X / den[:, None]
        Ju[:, 0:3] = Xw
        Jv[:, 3:6] = Xw
        Ju[:, 6:8] = -u[:, None] * Xw[:, :2]
        Jv[:, 6:8] = -v[:, None] * Xw[:, :2]
        Jw = J.T * np.concatenate([wt, wt])  # (8, 2N)
        A = Jw @ J
        g = Jw @ r_uv
        try:
            step = np.linalg.solve(A + 1e-12 * np.trace(A) * np.eye(8), g)
        except np.linalg.LinAlgError:
            break
        h -= step
        if np.max(np.abs(step)) < 1e-12:
            break
    Hn = np.append(h, 1.0).reshape(3, 3)
    H = np.linalg.inv(T2) @ Hn @ T1
    return H / H[2, 2]


def lmeds_homography(
    src: np.ndarray,
    dst: np.ndarray,
    n_samples: int = 100,
    seed: int | np.random.Generator = 0,
) -> np.ndarray | None:
    """Least-Median-of-Squares homography (Rousseeuw), vectorized over random 4-point samples.

    All ``n_samples`` minimal solutions are computed at once (batched 8×8 solves in normalized
    coordinates) and scored by the median squared transfer error over every match; the best
    one is returned unrefined (the Fair IRLS refines it). 100 samples leave a 0.5 % chance of
    never drawing an all-inlier sample at 45 % outliers (Rousseeuw & Leroy's count).
    """
    n = src.shape[0]
    if n < 4:
        return None
    rng = np.random.default_rng(seed)
    T1, T2 = hartley_normalization(src), hartley_normalization(dst)
    a = src @ T1[:2, :2].T + T1[:2, 2]
    b = dst @ T2[:2, :2].T + T2[:2, 2]
    # 4 distinct indices per sample: argsort of random keys, vectorized
    idx = np.argpartition(rng.random((n_samples, n)), 4, axis=1)[:, :4] if n > 4 else None
    if idx is None:
        idx = np.tile(np.arange(4), (1, 1))
    x, y = a[idx, 0], a[idx, 1]  # (S, 4)
    u, v = b[idx, 0], b[idx, 1]
    S = idx.shape[0]
    M = np.zeros((S, 8, 8))
    M[:, 0::2, 0], M[:, 0::2, 1], M[:, 0::2, 2] = x, y, 1.0
    M[:, 1::2, 3], M[:, 1::2, 4], M[:, 1::2, 5] = x, y, 1.0
    M[:, 0::2, 6], M[:, 0::2, 7] = -u * x, -u * y
    M[:, 1::2, 6], M[:, 1::2, 7] = -v * x, -v * y
    rhs = np.empty((S, 8))
    rhs[:, 0::2], rhs[:, 1::2] = u, v
    det = np.linalg.det(M)
    good = np.abs(det) > 1e-10
    if not good.any():
        return None
    h = np.linalg.solve(M[good], rhs[good][..., None])[..., 0]  # (G, 8)
    Hn = np.concatenate([h, np.ones((h.shape[0], 1))], axis=1).reshape(-1, 3, 3)
    q = Hn @ np.vstack([a.T, np.ones(n)])  # (G, 3, N)
    with np.errstate(divide="ignore", invalid="ignore"):
        w = 1.0 / q[:, 2]
        r2 = (q[:, 0] * w - b[:, 0]) ** 2 + (q[:, 1] * w - b[:, 1]) ** 2  # (G, N)
    r2 = np.where(np.isfinite(r2), r2, np.inf)
    med = np.partition(r2, n // 2, axis=1)[:, n // 2]
    best = int(np.argmin(med))
    if not np.isfinite(med[best]):
        return None
    H = np.linalg.inv(T2) @ Hn[best] @ T1
    return H / H[2, 2]


def find_homography(
    src: np.ndarray,
    dst: np.ndarray,
    method: str = "lmeds+fair",
    *,
    threshold: float = 3.0,
    inlier_sigmas: float = 2.0,
    fair_c: float = FAIR_C,
    seed: int = 0,
    lmeds_samples: int = 100,
    refine_rounds: int = 4,
) -> HomographyResult:
    """Robust homography from matches ``src`` → ``dst`` (N, 2 each, pixels).

    Parameters
    ----------
    method
        ``"lmeds+fair"`` (the paper's §3.3.2 estimator: :func:`lmeds_homography` then
        :func:`fair_refine`, module docstring), ``"lmeds"``
        (``cv2.findHomography(..., cv2.LMEDS)`` alone), ``"ransac"`` or ``"magsac"``
        (``cv2.USAC_MAGSAC``) with reprojection ``threshold`` px, for comparison.
    inlier_sigmas
        matches whose transfer error is below this many robust σ are inliers.
    seed
        RNG seed (LMedS and RANSAC sample at random).
    lmeds_samples
        random 4-point samples of :func:`lmeds_homography` (fewer suffice when the
        cluster constraint has already removed most outliers).
    refine_rounds
        at most this many rounds of Fair refinement on the inliers, each round
        re-selecting the inliers of the refined H (stops when they no longer change).

    Returns
    -------
    HomographyResult; ``H`` is None (no inlier) with fewer than 4 matches or a degenerate set.
    """
    a, b = _points(src, "src"), _points(dst, "dst")
    if a.shape != b.shape:
        raise ValueError(f"src/dst: {a.shape[0]} and {b.shape[0]} points differ")
    if method not in METHODS:
        raise ValueError(f"method: {method!r} not one of {', '.join(METHODS)}")
    n = a.shape[0]
    none = HomographyResult(None, np.zeros(n, dtype=bool), float("nan"))
    if n < 4:
        return none
    if method == "lmeds+fair":
        H, mask = lmeds_homography(a, b, lmeds_samples, seed), None
    else:
        cv2.setRNGSeed(seed)
        flag = {"lmeds": cv2.LMEDS, "ransac": cv2.RANSAC}.get(method, cv2.USAC_MAGSAC)
        H, mask = cv2.findHomography(a, b, flag, threshold)
    if H is None or not np.all(np.isfinite(H)) or abs(H[2, 2]) < 1e-12:
        return none
    H = H / H[2, 2]
    r = transfer_errors(H, a, b)
    sigma = robust_sigma(r)
    if method != "lmeds+fair":
        inl = mask.ravel().astype(bool) if mask is not None else r < threshold
        return HomographyResult(H, inl, sigma)
    inl = r <= inlier_sigmas * max(sigma, 1e-6)
    # Fair on the inliers, then the inliers of the refined H, until the set stops changing:
    # one round leaves the result depending on which LMedS sample won (±0.2 px on graffiti)
    for _ in range(refine_rounds):
        if inl.sum() < 4:
            break
        H = fair_refine(H, a[inl], b[inl], sigma, c=fair_c)
        r = transfer_errors(H, a, b)
        new = r <= inlier_sigmas * max(robust_sigma(r), 1e-6)
        sigma = robust_sigma(r[inl])
        if np.array_equal(new, inl):
            break
        inl = new
    return HomographyResult(H, inl, sigma)
