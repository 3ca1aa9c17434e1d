"""Fire-sensor grid: eqs. 5 and 6, the field of view, clamping and alarm extraction (§4.1.2)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from comets_core.messages import FireSensorReading
from dacle.grid import FireGrid
from dacle.sensor_model import FireSensorModel


def reading(
    pos=(150.0, 200.0, 40.0),
    yaw=0.3,
    pitch=-1.0,
    rng=60.0,
    h=1.0,
    v=1.0,
    det=True,
    t=0.0,
) -> FireSensorReading:
    return FireSensorReading(
        t=t,
        uav="marvin",
        value=1.0,
        detection=det,
        position=np.asarray(pos, dtype=float),
        yaw=yaw,
        pitch=pitch,
        max_range=rng,
        h_aperture=h,
        v_aperture=v,
        position_cov=np.eye(3),
    )


def test_eq5_eq6_hand_computed() -> None:
    p = np.array([0.5, 0.2])
    # eq. 5, P_D = 0.7, P_F = 0.2: 0.35 / (0.35 + 0.1) = 0.7777...; 0.14 / (0.14 + 0.16)
    np.testing.assert_allclose(
        FireGrid.bayes(p, True, 0.7, 0.2), [0.35 / 0.45, 0.14 / 0.30], rtol=1e-15
    )
    # eq. 6: 0.3 * 0.5 / (0.15 + 0.8 * 0.5) ; 0.3 * 0.2 / (0.06 + 0.8 * 0.8)
    np.testing.assert_allclose(
        FireGrid.bayes(p, False, 0.7, 0.2), [0.15 / 0.55, 0.06 / 0.70], rtol=1e-15
    )


def test_on_axis_cell_gets_eq5_with_model_values() -> None:
    # A 1-cell-wide strip right under a nadir sensor: range 10 m of 100 m, on the axis.
    model = FireSensorModel(pd0=0.8, pf0=0.1, edge_pf_factor=0.5)
    g = FireGrid(origin=(-0.5, -0.5), shape=(1, 1), model=model)
    r = reading(pos=(0.0, 0.0, 10.0), yaw=0.0, pitch=-math.pi / 2, rng=100.0)
    assert g.update(r) == 1
    w = 1.0 - (10.0 / 100.0) ** 2  # both off-axis angles are 0
    pf = 0.1 * (1 - 0.5 * (1 - w))
    pd = pf + w * (0.8 - 0.1)
    assert g.p[0, 0] == pytest.approx(pd * 0.5 / (pd * 0.5 + pf * 0.5), abs=1e-14)
    g.update(reading(pos=(0.0, 0.0, 10.0), yaw=0.0, pitch=-math.pi / 2, rng=100.0, det=False))
    p1 = pd * 0.5 / (pd * 0.5 + pf * 0.5)
    assert g.p[0, 0] == pytest.approx((1 - pd) * p1 / ((1 - pd) * p1 + (1 - pf) * (1 - p1)))


def test_pd_pf_decrease_with_range_and_angle_and_meet_at_border() -> None:
    m = FireSensorModel()
    rng = np.array([0.0, 30.0, 59.0, 60.0])
    w = m.weight(rng, np.zeros(4), np.zeros(4), 60.0, 1.0, 1.0)
    pd, pf = m.pd_pf(w)
    assert np.all(np.diff(pd) < 0) and np.all(np.diff(pf) < 0)
    assert pd[-1] == pytest.approx(pf[-1])  # the border carries no information
    wa = m.weight(np.zeros(3), np.array([0.0, 0.3, 0.5]), np.zeros(3), 60.0, 1.0, 1.0)
    assert np.all(np.diff(wa) < 0) and wa[-1] == 0.0


def test_window_update_equals_masked_whole_grid() -> None:
    rng = np.random.default_rng(3)
    heights = rng.uniform(0.0, 8.0, (400, 310))
    a = FireGrid(heights=heights)
    b = FireGrid(heights=heights)
    for k in range(200):
        r = reading(
            pos=(rng.uniform(0, 310), rng.uniform(0, 400), rng.uniform(5, 60)),
            yaw=rng.uniform(-4, 4),
            pitch=rng.uniform(-math.pi / 2, 0.5),
            rng=rng.uniform(20, 80),
            h=rng.uniform(0.05, 3.1),
            v=rng.uniform(0.05, 3.1),
            det=bool(k % 3),
        )
        assert a.update(r) == b.update_masked_whole(r)
    np.testing.assert_array_equal(a.p, b.p)


def test_cells_outside_the_view_are_untouched() -> None:
    g = FireGrid()
    g.update(reading())
    changed = g.p != 0.5
    inside, _, _ = g.pd_pf(reading(), slice(0, 400), slice(0, 310))
    assert np.all(inside[changed])
    assert 0 < changed.sum() <= inside.sum()


def test_clamping_lets_the_grid_recover() -> None:
    g = FireGrid(p_min=0.01, p_max=0.99)
    r_pos, r_neg = reading(det=True), reading(det=False)
    for _ in range(200):
        g.update(r_neg)
    assert g.p.min() == pytest.approx(0.01)
    for _ in range(30):
        g.update(r_pos)
    assert g.p.max() > 0.7  # a fire that starts later is still found


def test_alarm_moments_of_a_painted_region() -> None:
    g = FireGrid(origin=(0.0, 0.0), shape=(50, 40), heights=2.0, height_sigma=0.5)
    g.p[10:13, 20:26] = 0.9  # rows 10-12 (N 10.5..12.5), cols 20-25 (E 20.5..25.5)
    (a,) = g.alarms(t=5.0)
    assert a.n_cells == 18 and a.p == pytest.approx(0.9)
    np.testing.assert_allclose(a.position, [23.0, 11.5, 2.0])
    e = np.arange(20, 26) + 0.5
    n = np.arange(10, 13) + 0.5
    var_e = np.var(e) + 1 / 12
    var_n = np.var(n) + 1 / 12
    np.testing.assert_allclose(np.diag(a.cov), [var_e, var_n, 0.25], rtol=1e-12)
    assert a.cov[0, 1] == pytest.approx(0.0, abs=1e-12)
    np.linalg.cholesky(a.cov)


def test_alarm_std_widens_the_horizontal_covariance_only() -> None:
    """The region's cells are where the readings agree most, not where the fire is: grid
    alarms of evaluation missions lay 8-17 m from their fire, so alarm_std is added in E, N."""
    plain = FireGrid(origin=(0.0, 0.0), shape=(50, 40), heights=2.0, height_sigma=0.5)
    wide = FireGrid(origin=(0.0, 0.0), shape=(50, 40), heights=2.0, height_sigma=0.5, alarm_std=8.0)
    for g in (plain, wide):
        g.p[10:13, 20:26] = 0.9
    (a,), (b,) = plain.alarms(0.0), wide.alarms(0.0)
    np.testing.assert_allclose(b.position, a.position)
    np.testing.assert_allclose(b.cov - a.cov, np.diag([64.0, 64.0, 0.0]), atol=1e-12)
    with pytest.raises(ValueError, match="alarm_std"):
        FireGrid(shape=(10, 10), alarm_std=math.nan)


def test_one_cell_region_has_positive_definite_covariance() -> None:
    g = FireGrid(shape=(10, 10))
    g.p[4, 4] = 0.95
    (a,) = g.alarms(0.0)
    np.linalg.cholesky(a.cov)


def test_alarm_identity_persists_splits_and_new_regions() -> None:
    g = FireGrid(shape=(60, 60))
    g.p[10:20, 10:20] = 0.9
    (a,) = g.alarms(0.0)
    g.p[10:20, 18:20] = 0.5  # shrinks, still the same region
    g.p[40:45, 40:45] = 0.9  # a new one
    g.mark_changed()
    b = {x.id: x for x in g.alarms(1.0)}
    assert a.id in b and len(b) == 2
    assert b[a.id].n_cells == 80
    g.p[14:16, 10:20] = 0.5  # split in two: the larger part keeps the id
    g.p[10:14, 10:18] = 0.95
    g.mark_changed()
    c = g.alarms(2.0)
    ids = sorted(x.id for x in c)
    assert a.id in ids and len(ids) == 3
    keep = next(x for x in c if x.id == a.id)
    assert keep.n_cells == 32
    g.p[:] = 0.5
    g.mark_changed()
    assert g.alarms(3.0) == []


def test_downsample() -> None:
    g = FireGrid(shape=(400, 310))
    g.p[:4, :4] = 0.9
    d = g.downsample(4)
    assert d.shape == (100, 78) and d[0, 0] == pytest.approx(0.9)
    assert d[-1, -1] == pytest.approx(0.5)


def test_bad_configuration() -> None:
    with pytest.raises(ValueError, match="shape"):
        FireGrid(shape=(0, 3))
    with pytest.raises(ValueError, match="heights"):
        FireGrid(shape=(3, 3), heights=np.zeros((2, 2)))
    with pytest.raises(ValueError, match="p_min"):
        FireGrid(p_min=0.6)
    with pytest.raises(ValueError, match="pd0"):
        FireSensorModel(pd0=0.1, pf0=0.2)


def test_cached_alarms_equal_a_fresh_labelling() -> None:
    rng = np.random.default_rng(7)
    a, b = FireGrid(), FireGrid()
    for k in range(300):
        r = reading(
            pos=(rng.uniform(100, 200), rng.uniform(150, 250), 40.0),
            yaw=rng.uniform(-3, 3),
            pitch=-1.2,
            det=bool(rng.random() < 0.6),
        )
        a.update(r)
        b.update(r)
        b.mark_changed()
        fa, fb = a.alarms(float(k)), b.alarms(float(k))
        assert [(x.id, x.n_cells) for x in fa] == [(x.id, x.n_cells) for x in fb]
        for x, y in zip(fa, fb, strict=True):
            assert x.p == pytest.approx(y.p, abs=1e-12)
            np.testing.assert_allclose(x.position, y.position)


def test_fast_inside_model_equals_the_reference_inside_the_view() -> None:
    rng = np.random.default_rng(9)
    for model in (FireSensorModel(), FireSensorModel(pd0=0.999, pf0=0.3, h_exp=4.0, eps=0.05)):
        r = rng.uniform(0, 60, 500)
        a = rng.uniform(-0.5, 0.5, 500)
        b = rng.uniform(-0.4, 0.4, 500)
        pd_ref, pf_ref = model.pd_pf(model.weight(r, a, b, 60.0, 1.0, 0.8))
        pd, pf = model.pd_pf_inside(r, a, b, 60.0, 1.0, 0.8)
        np.testing.assert_allclose(pd, pd_ref, atol=1e-14)
        np.testing.assert_allclose(pf, pf_ref, atol=1e-14)
