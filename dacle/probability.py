"""Alarm probabilities: eqs. 3, 11 and 12 of paper §4.1.1 and §4.2.3.

All functions are vectorized over alarms (``p`` may be an array) and keep every probability
strictly inside ``(eps, 1 - eps)``: with the paper's infrared ``P_D = 1`` (Table I) eq. 12 would
send ``p`` to exactly 0 after a single miss and no later evidence could ever raise it again
("What the equations hide", docs/dacle.md).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: Default margin that keeps ``P_D``, ``P_F`` and alarm probabilities away from 0 and 1.
EPS = 0.01


def clamp(p: np.ndarray | float, eps: float = EPS) -> np.ndarray | float:
    """Clip a probability into ``[eps, 1 - eps]`` (occupancy-grid style, so beliefs can recover)."""
    if not 0.0 <= eps < 0.5:
        raise ValueError(f"eps must be in [0, 0.5), got {eps}")
    out = np.clip(p, eps, 1.0 - eps)
    return float(out) if np.ndim(out) == 0 else out


def initial_probability(pd: float, pf: float) -> float:
    r"""Eq. 3: the probability of a new image alarm, :math:`p_i(0) = P_D / (P_D + P_F)`.

    It is eq. 11 applied to a prior of 0.5 (paper §4.2.3).
    """
    if pd < 0 or pf < 0 or pd + pf <= 0:
        raise ValueError(f"pd={pd}, pf={pf}: need non-negative values, not both zero")
    return pd / (pd + pf)


def update_detected(
    p: np.ndarray | float, pd: Sequence[float] | np.ndarray, pf: Sequence[float] | np.ndarray
) -> np.ndarray | float:
    r"""Eq. 11: Bayes update of ``p`` with the measures associated to the alarm.

    .. math::
        p(k+1) = \frac{\prod_j P_{Dj}\, p(k)}{\prod_j P_{Dj}\, p(k) + \prod_j P_{Fj}\,[1 - p(k)]}

    ``pd``/``pf`` are the characterizations of the associated measures (one per measure; the
    last axis when ``p`` is an array of alarms). Computed in log-odds to stay exact for many
    measures (a product of 50 probabilities underflows nothing here).
    """
    pd_a = np.asarray(pd, dtype=np.float64)
    pf_a = np.asarray(pf, dtype=np.float64)
    llr = np.sum(np.log(pd_a), axis=-1) - np.sum(np.log(pf_a), axis=-1)
    return from_logodds(logodds(p) + llr)


def update_missed(p: np.ndarray | float, pd: float, pf: float) -> np.ndarray | float:
    r"""Eq. 12: negative information, alarm in a camera's view with no associated measure.

    .. math:: p(k+1) = \frac{(1 - P_D)\, p(k)}{(1 - P_D)\, p(k) + (1 - P_F)\,[1 - p(k)]}
    """
    p_a = np.asarray(p, dtype=np.float64)
    num = (1.0 - pd) * p_a
    out = num / (num + (1.0 - pf) * (1.0 - p_a))
    return float(out) if out.ndim == 0 else out


def detected_llr(pd: float | np.ndarray, pf: float | np.ndarray) -> np.ndarray | float:
    """Log-likelihood ratio of one detection, ``log(P_D / P_F)`` (one factor of eq. 11)."""
    return np.log(pd) - np.log(pf)


def missed_llr(pd: float | np.ndarray, pf: float | np.ndarray) -> np.ndarray | float:
    """Log-likelihood ratio of one miss, ``log((1 - P_D) / (1 - P_F))`` (eq. 12)."""
    return np.log1p(-np.asarray(pd, dtype=np.float64)) - np.log1p(-np.asarray(pf, dtype=np.float64))


def logodds(p: np.ndarray | float) -> np.ndarray | float:
    """``log(p / (1 - p))``; eqs. 5, 6, 11 and 12 are additions in this space."""
    p_a = np.asarray(p, dtype=np.float64)
    out = np.log(p_a) - np.log1p(-p_a)
    return float(out) if out.ndim == 0 else out


def from_logodds(lo: np.ndarray | float) -> np.ndarray | float:
    """Inverse of :func:`logodds` (a numerically stable logistic)."""
    lo_a = np.asarray(lo, dtype=np.float64)
    e = np.exp(-np.abs(lo_a))
    out = np.where(lo_a >= 0, 1.0 / (1.0 + e), e / (1.0 + e))
    return float(out) if out.ndim == 0 else out


def combine_independent(p_a: np.ndarray | float, p_b: np.ndarray | float) -> np.ndarray | float:
    """Fuse two posteriors of the same event from independent evidence, each from prior 0.5.

    This is how a fire-sensor grid alarm's probability joins the camera evidence on a track:
    ``logodds(p) = logodds(p_a) + logodds(p_b)`` (eq. 11 with a grid alarm as one "measure").
    """
    return from_logodds(np.asarray(logodds(p_a)) + np.asarray(logodds(p_b)))
