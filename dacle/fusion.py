"""Information-form fusion of associated measures into static alarms (paper §4.2.3, eqs. 9-10).

.. math::
    C_a^{-1}(k+1) = C_a^{-1}(k) + \\sum_j C_{mj}^{-1}(k+1)

    \\bar x_a(k+1) = C_a(k+1) \\Big[C_a^{-1}(k) \\bar x_a(k)
                     + \\sum_j C_{mj}^{-1}(k+1) x_{mj}(k+1)\\Big]

the information filter of Ridley et al. (2002) with a static state, so measures can be fused in
any order and with any latency (§4.2.1). Every function is vectorized over alarms and measures.
"""

from __future__ import annotations

import numpy as np


def inv3(C: np.ndarray) -> np.ndarray:
    """Batched inverse of symmetric 3×3 matrices ``(..., 3, 3)`` (adjugate / determinant).

    Closed form: a dozen array operations instead of one LAPACK call per matrix, exactly
    symmetric by construction. Raises ``np.linalg.LinAlgError`` for a singular matrix.
    """
    C = np.asarray(C, dtype=np.float64)
    a, b, c = C[..., 0, 0], C[..., 1, 1], C[..., 2, 2]
    d, e, f = C[..., 0, 1], C[..., 1, 2], C[..., 0, 2]
    A = b * c - e * e
    B = a * c - f * f
    Cc = a * b - d * d
    D = f * e - d * c
    E = d * f - a * e
    F = d * e - b * f
    det = a * A + d * D + f * F
    if np.any(det == 0) or not np.all(np.isfinite(det)):
        raise np.linalg.LinAlgError("singular 3×3 covariance or information matrix")
    out = np.empty(C.shape)
    out[..., 0, 0], out[..., 1, 1], out[..., 2, 2] = A / det, B / det, Cc / det
    out[..., 0, 1] = out[..., 1, 0] = D / det
    out[..., 1, 2] = out[..., 2, 1] = E / det
    out[..., 0, 2] = out[..., 2, 0] = F / det
    return out


def to_information(x: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(Y, y) = (C⁻¹, C⁻¹ x)`` for ``x`` ``(..., 3)`` and ``C`` ``(..., 3, 3)``."""
    Y = inv3(C)
    return Y, np.einsum("...ij,...j->...i", Y, x)


def from_information(Y: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(x, C) = (Y⁻¹ y, Y⁻¹)``, the inverse of :func:`to_information`."""
    C = inv3(Y)
    return np.einsum("...ij,...j->...i", C, y), C


def fuse_one(
    x_a: np.ndarray, C_a: np.ndarray, x_m: np.ndarray, C_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Eqs. 9-10 for one alarm ``(3,), (3, 3)`` and its ``M`` measures ``(M, 3), (M, 3, 3)``."""
    Y_a, y_a = to_information(np.asarray(x_a, float), np.asarray(C_a, float))
    Y_m, y_m = to_information(np.asarray(x_m, float), np.asarray(C_m, float))
    return from_information(Y_a + Y_m.sum(axis=0), y_a + y_m.sum(axis=0))


def fuse(
    x_a: np.ndarray,
    C_a: np.ndarray,
    alarm_of_measure: np.ndarray,
    x_m: np.ndarray,
    C_m: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eqs. 9-10 for all alarms at once.

    Parameters
    ----------
    x_a, C_a
        ``(L, 3)`` and ``(L, 3, 3)`` alarm states.
    alarm_of_measure
        ``(N,)`` index of the alarm each measure is associated to, ``-1`` for none.
    x_m, C_m
        ``(N, 3)`` and ``(N, 3, 3)`` measures.

    Returns
    -------
    x, C, updated
        New states (copies; untouched alarms keep theirs exactly) and the ``(L,)`` mask of the
        alarms that received at least one measure.
    """
    L = x_a.shape[0]
    sel = np.flatnonzero(alarm_of_measure >= 0)
    x_new, C_new = x_a.copy(), C_a.copy()
    updated = np.zeros(L, dtype=bool)
    if sel.size == 0:
        return x_new, C_new, updated
    idx = alarm_of_measure[sel]
    Y_m, y_m = to_information(x_m[sel], C_m[sel])
    # Sum the information per alarm with bincount (faster than np.add.at for 3×3 blocks).
    Ysum = np.stack(
        [np.bincount(idx, weights=Y_m[:, k // 3, k % 3], minlength=L) for k in range(9)], -1
    ).reshape(L, 3, 3)
    ysum = np.stack([np.bincount(idx, weights=y_m[:, k], minlength=L) for k in range(3)], -1)
    hit = np.unique(idx)
    updated[hit] = True
    Y_a, y_a = to_information(x_a[hit], C_a[hit])
    x_new[hit], C_new[hit] = from_information(Y_a + Ysum[hit], y_a + ysum[hit])
    return x_new, C_new, updated
