"""Eqs. 3, 11 and 12 on hand-computed cases (paper §4.1.1, §4.2.3)."""

from __future__ import annotations

import numpy as np
import pytest

from dacle import probability as prob


def test_eq3_initial_probability_visual_and_ir() -> None:
    # Table I visual: P_D = 0.892, P_F = 0.031 -> 0.892 / 0.923
    assert prob.initial_probability(0.892, 0.031) == pytest.approx(0.9664138678223185, abs=1e-15)
    # Table I infrared: 1 / 1.089 = 0.918... > 0.9 (the "one frame confirms" trap)
    assert prob.initial_probability(1.0, 0.089) == pytest.approx(1 / 1.089, abs=1e-15)


def test_eq3_is_eq11_from_half() -> None:
    for pd, pf in [(0.892, 0.031), (0.7, 0.2), (0.99, 0.089)]:
        assert prob.update_detected(0.5, [pd], [pf]) == pytest.approx(
            prob.initial_probability(pd, pf), abs=1e-14
        )


def test_eq11_two_measures_hand_computed() -> None:
    # p = 0.6, P_D = (0.9, 0.8), P_F = (0.1, 0.2):
    # num = 0.72 * 0.6 = 0.432; den = 0.432 + 0.02 * 0.4 = 0.44 -> 0.981818...
    assert prob.update_detected(0.6, [0.9, 0.8], [0.1, 0.2]) == pytest.approx(
        0.432 / 0.44, abs=1e-14
    )


def test_eq11_vectorized_over_alarms() -> None:
    p = np.array([0.2, 0.5, 0.9])
    out = prob.update_detected(p, np.full((3, 1), 0.8), np.full((3, 1), 0.1))
    expect = 0.8 * p / (0.8 * p + 0.1 * (1 - p))
    np.testing.assert_allclose(out, expect, rtol=1e-14)


def test_eq12_hand_computed() -> None:
    # p = 0.8, P_D = 0.9, P_F = 0.1: num = 0.1 * 0.8 = 0.08; den = 0.08 + 0.9 * 0.2 = 0.26
    assert prob.update_missed(0.8, 0.9, 0.1) == pytest.approx(0.08 / 0.26, abs=1e-15)


def test_eq12_with_pd_one_is_absorbing_and_clamp_prevents_it() -> None:
    assert prob.update_missed(0.95, 1.0, 0.089) == 0.0  # the paper's P_D = 100 %
    pd = prob.clamp(1.0)
    p = prob.update_missed(0.95, pd, 0.089)
    assert 0.0 < p < 0.2
    # ...and the belief can recover with later detections
    assert prob.update_detected(p, [pd] * 3, [0.089] * 3) > 0.9


def test_llr_forms_match_equations() -> None:
    p = 0.37
    lo = prob.logodds(p)
    assert prob.from_logodds(lo + prob.detected_llr(0.8, 0.1)) == pytest.approx(
        prob.update_detected(p, [0.8], [0.1]), abs=1e-15
    )
    assert prob.from_logodds(lo + prob.missed_llr(0.8, 0.1)) == pytest.approx(
        prob.update_missed(p, 0.8, 0.1), abs=1e-15
    )


def test_combine_independent_is_bayes_with_half_prior() -> None:
    a, b = 0.7, 0.9
    assert prob.combine_independent(a, b) == pytest.approx(a * b / (a * b + (1 - a) * (1 - b)))


def test_bad_inputs() -> None:
    with pytest.raises(ValueError, match="pd"):
        prob.initial_probability(0.0, 0.0)
    with pytest.raises(ValueError, match="eps"):
        prob.clamp(0.5, eps=0.7)
