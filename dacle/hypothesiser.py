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
    """``Δᵀ S⁻¹ Δ`` for ``(P, 3)`` innovations and ``(P, 3, 3)`` covariances."""
    sol = np.linalg.solve(S, delta[..., None])[..., 0]
    return np.einsum("pi,pi->p", delta, sol)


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
    lam_a = np.linalg.eigvalsh(C_a)[:, -1]
    lam_m = np.linalg.eigvalsh(C_m)[:, -1]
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
