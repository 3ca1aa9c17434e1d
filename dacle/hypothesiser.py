"""Gating of alarm-measure pairs by the Mahalanobis distance of eq. 8 (paper §4.2.2).

.. math::
    d_{ij}^2 = (x_{ai} - x_{mj})^T S_{ij}^{-1} (x_{ai} - x_{mj}) \\le d^2, \\qquad
    S_{ij} = C_{ai} + C_{mj}

The paper's gate is ``d² = 9``. On a 3-D innovation χ²₃(9) leaves about 2.9 % of correct
associations outside (the paper's "< 0.1 %" holds near 16.3); the default keeps the paper's
value, the tracker merges the duplicate tracks this creates (docs/dacle.md).

:func:`gate` prunes pairs with a kd-tree before the exact test: ``d² ≤ g`` implies
``|Δ|² ≤ g · λ_max(S) ≤ g · (λ_max(C_a) + λ_max(C_m))``, a Euclidean ball that contains every
pair the gate can accept, so the result equals the dense test (:func:`gate_dense`).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

#: χ²₃ quantiles: 9 (paper, 97.1 %), 11.34 (99 %), 16.27 (99.9 %).
PAPER_GATE = 9.0


def mahalanobis2(delta: np.ndarray, S: np.ndarray) -> np.ndarray:
    """``Δᵀ S⁻¹ Δ`` for ``(P, 3)`` innovations and ``(P, 3, 3)`` symmetric covariances.

    Closed form through the adjugate of the symmetric 3×3 ``S`` (a dozen array operations
    instead of one LAPACK call per pair): ``Δᵀ adj(S) Δ / det(S)``.
    """
    a, b, c = S[..., 0, 0], S[..., 1, 1], S[..., 2, 2]
    d, e, f = S[..., 0, 1], S[..., 1, 2], S[..., 0, 2]
    A = b * c - e * e
    B = a * c - f * f
    C = a * b - d * d
    D = f * e - d * c  # adj[0, 1]
    E = d * f - a * e  # adj[1, 2]
    F = d * e - b * f  # adj[0, 2]
    det = a * A + d * D + f * F
    x, y, z = delta[..., 0], delta[..., 1], delta[..., 2]
    q = A * x * x + B * y * y + C * z * z + 2.0 * (D * x * y + E * y * z + F * x * z)
    return q / det


def max_eigenvalue(C: np.ndarray) -> np.ndarray:
    """Largest eigenvalue of symmetric 3×3 matrices ``(N, 3, 3)``, closed form (Smith 1961)."""
    a, b, c = C[:, 0, 0], C[:, 1, 1], C[:, 2, 2]
    d, e, f = C[:, 0, 1], C[:, 1, 2], C[:, 0, 2]
    q = (a + b + c) / 3.0
    p1 = d * d + e * e + f * f
    p2 = (a - q) ** 2 + (b - q) ** 2 + (c - q) ** 2 + 2.0 * p1
    p = np.sqrt(p2 / 6.0)
    safe = np.where(p > 0, p, 1.0)
    ba, bb, bc = (a - q) / safe, (b - q) / safe, (c - q) / safe
    bd, be, bf = d / safe, e / safe, f / safe
    det_b = ba * (bb * bc - be * be) - bd * (bd * bc - be * bf) + bf * (bd * be - bb * bf)
    phi = np.arccos(np.clip(det_b / 2.0, -1.0, 1.0)) / 3.0
    return np.where(p > 0, q + 2.0 * p * np.cos(phi), q)


def gate_dense(
    x_a: np.ndarray, C_a: np.ndarray, x_m: np.ndarray, C_m: np.ndarray, gate: float = PAPER_GATE
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. 8 on every alarm × measure pair (the reference; ``O(L·N)`` memory)."""
    L, N = x_a.shape[0], x_m.shape[0]
    if L == 0 or N == 0:
        e = np.zeros(0, dtype=np.int64)
        return e, e.copy(), np.zeros(0)
    ai, mj = np.divmod(np.arange(L * N), N)
    d2 = mahalanobis2(x_a[ai] - x_m[mj], C_a[ai] + C_m[mj])
    keep = d2 <= gate
    return ai[keep], mj[keep], d2[keep]


def gate(
    x_a: np.ndarray, C_a: np.ndarray, x_m: np.ndarray, C_m: np.ndarray, gate: float = PAPER_GATE
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs ``(alarm i, measure j, d²_ij)`` passing eq. 8, kd-tree pruned (module docstring).

    Parameters
    ----------
    x_a, C_a
        ``(L, 3)`` alarm positions and ``(L, 3, 3)`` covariances.
    x_m, C_m
        ``(N, 3)`` measure positions and ``(N, 3, 3)`` covariances.
    gate
        Threshold ``d²`` (9 in the paper).
    """
    L, N = x_a.shape[0], x_m.shape[0]
    if L == 0 or N == 0:
        e = np.zeros(0, dtype=np.int64)
        return e, e.copy(), np.zeros(0)
    # closed-form eigenvalues, padded: the ball must contain every pair eq. 8 can accept
    lam_a = max_eigenvalue(C_a) * (1 + 1e-9) + 1e-12
    lam_m = max_eigenvalue(C_m) * (1 + 1e-9) + 1e-12
    # Query from the side whose bound uses the other side's smaller maximum eigenvalue.
    if lam_m.max() <= lam_a.max():
        tree_pts, query_pts = x_m, x_a
        radius = np.sqrt(gate * (lam_a + lam_m.max())) * (1 + 1e-9)
        from_alarms = True
    else:
        tree_pts, query_pts = x_a, x_m
        radius = np.sqrt(gate * (lam_m + lam_a.max())) * (1 + 1e-9)
        from_alarms = False
    hits = cKDTree(tree_pts).query_ball_point(query_pts, radius, return_sorted=False)
    counts = np.fromiter((len(h) for h in hits), dtype=np.int64, count=len(hits))
    if counts.sum() == 0:
        e = np.zeros(0, dtype=np.int64)
        return e, e.copy(), np.zeros(0)
    q = np.repeat(np.arange(len(hits)), counts)
    t = np.fromiter((k for h in hits for k in h), dtype=np.int64, count=int(counts.sum()))
    ai, mj = (q, t) if from_alarms else (t, q)
    d2 = mahalanobis2(x_a[ai] - x_m[mj], C_a[ai] + C_m[mj])
    keep = d2 <= gate
    return ai[keep], mj[keep], d2[keep]
