"""Eqs. 8-10: gating, association and information fusion against closed forms and Stone Soup."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from benchmarks.bench_dacle import association_problem, stonesoup_pipeline
from dacle.associator import associate_nearest
from dacle.fusion import fuse, fuse_one
from dacle.hypothesiser import gate, gate_dense, mahalanobis2


def test_eq9_eq10_hand_computed_diagonal() -> None:
    # Scalar per axis: C_a = 4, x_a = 0; measures C = 1 at 1 and C = 4 at 3 (axis E)
    x_a, C_a = np.zeros(3), np.eye(3) * 4.0
    x_m = np.array([[1.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    C_m = np.stack([np.eye(3), np.eye(3) * 4.0])
    x, C = fuse_one(x_a, C_a, x_m, C_m)
    # information 1/4 + 1 + 1/4 = 1.5 -> C = 2/3; x = (0 + 1 + 3/4) / 1.5 = 7/6
    np.testing.assert_allclose(np.diag(C), [2 / 3] * 3, rtol=1e-14)
    np.testing.assert_allclose(x, [7 / 6, 0.0, 0.0], atol=1e-14)


def test_batched_fusion_equals_closed_form_sum_of_inverses() -> None:
    prob = association_problem(50, 200, seed=4)
    rng = np.random.default_rng(0)
    alarm_of = rng.integers(-1, 50, 200)
    x, C, upd = fuse(prob["xa"], prob["Ca"], alarm_of, prob["xm"], prob["Cm"])
    for i in range(50):
        sel = alarm_of == i
        if not sel.any():
            assert not upd[i]
            np.testing.assert_array_equal(x[i], prob["xa"][i])
            continue
        Y = np.linalg.inv(prob["Ca"][i]) + sum(np.linalg.inv(c) for c in prob["Cm"][sel])
        y = np.linalg.inv(prob["Ca"][i]) @ prob["xa"][i] + sum(
            np.linalg.inv(c) @ m for c, m in zip(prob["Cm"][sel], prob["xm"][sel], strict=True)
        )
        np.testing.assert_allclose(C[i], np.linalg.inv(Y), rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(x[i], np.linalg.solve(Y, y), rtol=1e-9, atol=1e-9)


def test_information_form_equals_sequential_covariance_kalman() -> None:
    prob = association_problem(1, 5, seed=5)
    x, C = prob["xa"][0], prob["Ca"][0]
    for xm, Cm in zip(prob["xm"], prob["Cm"], strict=True):
        K = C @ np.linalg.inv(C + Cm)
        x, C = x + K @ (xm - x), (np.eye(3) - K) @ C
    xf, Cf = fuse_one(prob["xa"][0], prob["Ca"][0], prob["xm"], prob["Cm"])
    np.testing.assert_allclose(xf, x, atol=1e-9)
    np.testing.assert_allclose(Cf, C, atol=1e-9)


def test_kdtree_gate_equals_dense_gate() -> None:
    for seed in range(4):
        prob = association_problem(300, 300, seed=seed)
        a = gate(prob["xa"], prob["Ca"], prob["xm"], prob["Cm"])
        b = gate_dense(prob["xa"], prob["Ca"], prob["xm"], prob["Cm"])
        ka = sorted(zip(a[0].tolist(), a[1].tolist(), strict=True))
        kb = sorted(zip(b[0].tolist(), b[1].tolist(), strict=True))
        assert ka == kb and len(ka) > 100
    empty = gate(np.zeros((0, 3)), np.zeros((0, 3, 3)), prob["xm"], prob["Cm"])
    assert empty[0].size == 0


def test_gate_is_eq8_with_S_sum_of_covariances() -> None:
    xa, Ca = np.zeros((1, 3)), np.eye(3)[None] * 2.0
    xm = np.array([[4.0, 0.0, 0.0], [4.3, 0.0, 0.0]])
    Cm = np.stack([np.eye(3) * 0.5] * 2)  # S = 2.5 I: d² = 16 / 2.5 = 6.4 and 7.396
    ai, mj, d2 = gate(xa, Ca, xm, Cm, gate=7.0)
    assert mj.tolist() == [0] and d2[0] == pytest.approx(6.4)
    assert mahalanobis2(xm - xa, Ca + Cm)[1] == pytest.approx(4.3**2 / 2.5)


def test_nearest_per_uav_and_several_uavs_on_one_alarm() -> None:
    # alarm 0 at the origin; measures 0, 1 from UAV 0 (1 nearer), measure 2 from UAV 1
    ai = np.array([0, 0, 0, 1])
    mj = np.array([0, 1, 2, 2])
    d2 = np.array([4.0, 1.0, 2.0, 5.0])
    asc = associate_nearest(ai, mj, d2, np.array([0, 0, 1]), 4)
    assert asc.alarm.tolist() == [-1, 0, 0, -1]
    assert asc.suppressed.tolist() == [True, False, False, False]
    assert asc.unassociated.tolist() == [False, False, False, True]


def test_measure_goes_to_its_nearest_alarm() -> None:
    ai, mj, d2 = np.array([0, 1]), np.array([0, 0]), np.array([3.0, 0.5])
    asc = associate_nearest(ai, mj, d2, np.zeros(1, dtype=int), 1)
    assert asc.alarm.tolist() == [1]


def test_fused_states_equal_stone_soup_on_the_same_associations() -> None:
    pytest.importorskip("stonesoup")
    prob = association_problem(30, 30, seed=6, n_uavs=1)
    run, _, _ = stonesoup_pipeline(prob)
    ss = run()
    alarm_of = np.full(30, -1)
    for i, v in ss.items():
        if v is not None:
            alarm_of[v[2]] = i
    assert (alarm_of >= 0).sum() >= 10
    x, C, upd = fuse(prob["xa"], prob["Ca"], alarm_of, prob["xm"], prob["Cm"])
    for i, v in ss.items():
        if v is None:
            assert not upd[i]
            continue
        np.testing.assert_allclose(x[i], v[0], rtol=0, atol=1e-9)
        np.testing.assert_allclose(C[i], v[1], rtol=0, atol=1e-9)
    # and our own gate + nearest neighbour agrees with Stone Soup's GNN where it is one-to-one
    ai, mj, d2 = gate(prob["xa"], prob["Ca"], prob["xm"], prob["Cm"])
    ours = associate_nearest(ai, mj, d2, np.zeros(30, dtype=int), 30)
    agree = np.mean(ours.alarm[alarm_of >= 0] == alarm_of[alarm_of >= 0])
    assert agree > 0.8


def test_static_fusion_is_order_independent() -> None:
    """§4.2.1: static alarms let measures be fused in any order and with any latency."""
    prob = association_problem(1, 30, seed=8)
    rng = np.random.default_rng(3)
    x0, C0 = fuse_one(prob["xa"][0], prob["Ca"][0], prob["xm"], prob["Cm"])
    for _ in range(5):
        order = rng.permutation(30)
        x, C = prob["xa"][0], prob["Ca"][0]
        for k in np.array_split(order, 4):  # in four late batches, shuffled
            x, C = fuse_one(x, C, prob["xm"][k], prob["Cm"][k])
        np.testing.assert_allclose(x, x0, atol=1e-9)
        np.testing.assert_allclose(C, C0, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(
    n_alarms=st.integers(0, 12),
    n_measures=st.integers(0, 25),
    n_uavs=st.integers(1, 3),
    seed=st.integers(0, 10_000),
)
def test_association_invariants(n_alarms, n_measures, n_uavs, seed) -> None:
    rng = np.random.default_rng(seed)
    xa = rng.uniform(0, 30, (n_alarms, 3))
    xm = rng.uniform(0, 30, (n_measures, 3))
    Ca = np.repeat(np.eye(3)[None] * 4.0, n_alarms, 0)
    Cm = np.repeat(np.eye(3)[None] * 2.0, n_measures, 0)
    uav = rng.integers(0, n_uavs, n_measures)
    ai, mj, d2 = gate(xa, Ca, xm, Cm)
    asc = associate_nearest(ai, mj, d2, uav, n_measures)
    gated = {(int(a), int(m)): float(d) for a, m, d in zip(ai, mj, d2, strict=True)}
    seen = set()
    for m in range(n_measures):
        a = int(asc.alarm[m])
        mine = [d for (aa, mm), d in gated.items() if mm == m]
        if a >= 0:
            assert (a, m) in gated and gated[(a, m)] == min(mine)  # its nearest gated alarm
            assert (a, int(uav[m])) not in seen  # one measure per (alarm, UAV)
            seen.add((a, int(uav[m])))
            assert not asc.suppressed[m]
        elif asc.suppressed[m]:
            assert mine  # suppressed only if some gate accepted it
        else:
            assert not mine  # a new track only if no gate accepted it


def test_closed_form_mahalanobis_and_eigenvalues_match_lapack() -> None:
    from dacle.hypothesiser import max_eigenvalue

    prob = association_problem(200, 200, seed=9)
    S = prob["Ca"] + prob["Cm"]
    delta = prob["xa"] - prob["xm"]
    ref = np.einsum("pi,pi->p", delta, np.linalg.solve(S, delta[..., None])[..., 0])
    np.testing.assert_allclose(mahalanobis2(delta, S), ref, rtol=1e-10)
    np.testing.assert_allclose(max_eigenvalue(S), np.linalg.eigvalsh(S)[:, -1], rtol=1e-10)
    iso = np.repeat(np.eye(3)[None] * 2.5, 3, 0)  # repeated eigenvalues (p = 0 branch)
    np.testing.assert_allclose(max_eigenvalue(iso), 2.5)


def test_closed_form_inverse_matches_lapack() -> None:
    from dacle.fusion import inv3

    prob = association_problem(300, 1, seed=10)
    np.testing.assert_allclose(inv3(prob["Ca"]), np.linalg.inv(prob["Ca"]), rtol=1e-10, atol=1e-14)
    one = inv3(np.diag([4.0, 0.25, 1e-4]))
    np.testing.assert_allclose(one, np.diag([0.25, 4.0, 1e4]))
    with pytest.raises(np.linalg.LinAlgError):
        inv3(np.zeros((3, 3)))
