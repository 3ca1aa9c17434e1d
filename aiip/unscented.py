"""The scaled Unscented Transform (Julier & Uhlmann 1997; van der Merwe's scaled sigma points).

Paper §3.2 propagates the pose covariance C_s, the pixel covariance C_o and the map's error
through the non-linear geolocation ``x_m = f(o, x_s, D)`` (eq. 1) with the Unscented Transform.
This module is the general transform; :mod:`aiip.geolocation` applies it to eq. 1.

Parameter choice (see docs/geometry.md). The classic small ``alpha`` (1e-3) gives
``W_0 = λ / (n + λ) ≈ -10⁶`` for the centre point: the covariance becomes a difference of huge
numbers and is easily indefinite. We default to ``alpha = 1, beta = 2, kappa = 0``: then
``λ = 0``, the mean weight of the centre is 0, the covariance weight of the centre is
``1 - alpha² + beta = 2`` and every other weight is ``1 / (2n)``. **All covariance weights are
non-negative**, so ``C = Σ W_i (y_i - ȳ)(y_i - ȳ)ᵀ`` is positive semi-definite by construction,
whatever ``f`` does; the price is a spread of ``√n`` σ, which for eq. 1 (n = 11) is ±3.3 σ.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from comets_core.validation import SCALE_FLOOR, SEMIDEFINITE_RTOL, check_covariance


class SigmaPoints(NamedTuple):
    """Sigma points ``(2n+1, n)`` (order: centre, mean + columns, mean - columns) and weights."""

    points: np.ndarray
    wm: np.ndarray
    wc: np.ndarray


def _check(mean: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(mean, dtype=np.float64)
    if x.ndim != 1 or x.size == 0:
        raise ValueError(f"mean: expected a non-empty vector, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("mean: contains NaN or infinity")
    # semi-definiteness is checked where the square root is taken (matrix_sqrt)
    return x, check_covariance(cov, x.size, "cov", definite="any")


def matrix_sqrt(P: np.ndarray) -> np.ndarray:
    """A lower-triangular ``L`` with ``L Lᵀ = P`` (Cholesky; the symmetric eigen square root
    when ``P`` is only semi-definite, e.g. a state with zero variance)."""
    try:
        return np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        w, V = np.linalg.eigh(0.5 * (P + P.T))
        if w.min() < -SEMIDEFINITE_RTOL * max(abs(w.max()), SCALE_FLOOR):
            raise ValueError("cov: not positive semi-definite") from None
        return V * np.sqrt(np.clip(w, 0.0, None))


def merwe_weights(n: int, alpha: float, beta: float, kappa: float) -> tuple[np.ndarray, ...]:
    """Mean and covariance weights of the scaled sigma points (van der Merwe 2004)."""
    lam = alpha * alpha * (n + kappa) - n
    if n + lam <= 0:
        raise ValueError(f"alpha/kappa: n + λ = {n + lam} must be positive")
    wm = np.full(2 * n + 1, 0.5 / (n + lam))
    wc = wm.copy()
    wm[0] = lam / (n + lam)
    wc[0] = lam / (n + lam) + (1.0 - alpha * alpha + beta)
    return wm, wc


def sigma_points(
    mean: np.ndarray, cov: np.ndarray, alpha: float = 1.0, beta: float = 2.0, kappa: float = 0.0
) -> SigmaPoints:
    """Scaled sigma points, in the same order as ``filterpy``'s ``MerweScaledSigmaPoints``."""
    x, P = _check(mean, cov)
    n = x.size
    wm, wc = merwe_weights(n, alpha, beta, kappa)
    lam = alpha * alpha * (n + kappa) - n
    L = matrix_sqrt((n + lam) * P)
    pts = np.empty((2 * n + 1, n))
    pts[0] = x
    pts[1 : n + 1] = x + L.T  # rows of Lᵀ are the columns of L
    pts[n + 1 :] = x - L.T
    return SigmaPoints(pts, wm, wc)


def unscented_transform(
    f: Callable[[np.ndarray], np.ndarray],
    mean: np.ndarray,
    cov: np.ndarray,
    alpha: float = 1.0,
    beta: float = 2.0,
    kappa: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Propagate ``(mean, cov)`` through ``y = f(x)`` by the scaled Unscented Transform.

    Parameters
    ----------
    f
        vectorized function: ``(2n+1, n)`` sigma points → ``(2n+1, m)`` images (one call, no
        Python loop over sigma points).
    mean
        (n,), cov : (n, n) symmetric positive semi-definite.
    alpha, beta, kappa
        sigma-point scaling (module docstring for the defaults).

    Returns
    -------
    (y_mean (m,), y_cov (m, m)), with ``y_mean = Σ Wm_i y_i`` and
    ``y_cov = Σ Wc_i (y_i - y_mean)(y_i - y_mean)ᵀ``. NaNs in ``f``'s output propagate: callers
    that can fail per sigma point (a ray that misses the terrain) use :func:`sigma_points` and
    :func:`combine` and check the images first, as :mod:`aiip.geolocation` does.
    """
    sp = sigma_points(mean, cov, alpha, beta, kappa)
    y = np.asarray(f(sp.points), dtype=np.float64)
    if y.ndim == 1:
        y = y[:, None]
    if y.shape[0] != sp.points.shape[0]:
        raise ValueError(f"f: returned {y.shape[0]} rows for {sp.points.shape[0]} sigma points")
    return combine(y, sp.wm, sp.wc)


def combine(y: np.ndarray, wm: np.ndarray, wc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weighted mean and covariance of transformed sigma points ``y`` (2n+1, m)."""
    y_mean = wm @ y
    dy = y - y_mean
    y_cov = (dy * wc[:, None]).T @ dy
    return y_mean, 0.5 * (y_cov + y_cov.T)
