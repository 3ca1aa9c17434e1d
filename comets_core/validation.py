"""Domain checks on numbers the application exchanges, in one place, with named tolerances.

The blackboard only checks generic things (types, finite numbers, sizes, array shapes); what a
covariance must be is the application's. :func:`check_covariance` is the one covariance check:
the messages (:mod:`comets_core.messages`, registered on the blackboard keys by
:func:`comets_core.messages.register_checks`), geolocation and the unscented transform use it.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from scipy.linalg.lapack import dpotrf as _potrf

#: a covariance is symmetric when ``max|C - Cᵀ| <= SYMMETRY_RTOL * max|C|``
SYMMETRY_RTOL = 1e-9
#: a covariance is positive semi-definite when its smallest eigenvalue is at least
#: ``-SEMIDEFINITE_RTOL`` times its largest (round-off of a product like ``J C Jᵀ``)
SEMIDEFINITE_RTOL = 1e-9
#: the scale of an all-zero matrix, so that relative tolerances stay defined
SCALE_FLOOR = 1e-300

Definiteness = Literal["positive", "semi", "any"]


class CovarianceError(ValueError):
    """A covariance that is not one; the text names the field and what is wrong."""


def check_covariance(
    value: Any, n: int | None, name: str, *, definite: Definiteness = "positive"
) -> np.ndarray:
    """``value`` as a float64 covariance, or :class:`CovarianceError` naming ``name``.

    It must be square (``n×n`` when ``n`` is given), finite and symmetric to
    :data:`SYMMETRY_RTOL`; ``definite`` asks for positive-definite (Cholesky), positive
    semi-definite (eigenvalues, to :data:`SEMIDEFINITE_RTOL`) or nothing more.

    Examples
    --------
    >>> check_covariance([[2.0, 0.5], [0.5, 1.0]], 2, "cov").shape
    (2, 2)
    >>> check_covariance([[1.0, 2.0], [2.0, 1.0]], 2, "pos_cov")
    Traceback (most recent call last):
    ...
    comets_core.validation.CovarianceError: pos_cov: covariance not positive-definite
    """
    try:
        c = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise CovarianceError(f"{name}: not numeric ({exc})") from None
    size = c.shape[0] if c.ndim == 2 and n is None else n
    if c.ndim != 2 or c.shape != (size, size) or c.shape[0] == 0:
        want = f"({n}, {n})" if n is not None else "square"
        raise CovarianceError(f"{name}: expected shape {want}, got {c.shape}")
    if not np.isfinite(c).all():
        raise CovarianceError(f"{name}: contains NaN or infinity")
    scale = max(float(np.abs(c).max()), SCALE_FLOOR)
    if np.abs(c - c.T).max() > SYMMETRY_RTOL * scale:
        raise CovarianceError(f"{name}: covariance not symmetric")
    if definite == "positive":
        # Cholesky straight from LAPACK (np.linalg.cholesky costs 4x more on a 3x3): info > 0
        # when the matrix is not positive-definite
        if _potrf(c, lower=1, clean=0)[1] != 0:
            raise CovarianceError(f"{name}: covariance not positive-definite")
    elif definite == "semi" and not is_semidefinite(c):
        raise CovarianceError(f"{name}: covariance not positive semi-definite")
    return c


def is_semidefinite(c: np.ndarray) -> bool:
    """Whether the symmetric ``c`` is positive semi-definite to :data:`SEMIDEFINITE_RTOL`."""
    w = np.linalg.eigvalsh(0.5 * (c + c.T))
    return bool(w.min() >= -SEMIDEFINITE_RTOL * max(abs(float(w.max())), SCALE_FLOOR))
