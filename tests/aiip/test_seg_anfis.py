"""aiip.anfis: first-order Sugeno ANFIS with hybrid learning, on known nonlinear functions."""

from __future__ import annotations

import numpy as np
import pytest

from aiip.anfis import ANFIS


def _sinc2(X: np.ndarray) -> np.ndarray:
    return np.sinc(X[:, 0] / np.pi) * np.sinc(X[:, 1] / np.pi)


def test_fits_jang_sinc_surface_and_generalizes() -> None:
    # Jang (1993) example 1: sin(x)/x * sin(y)/y from an 11x11 grid on [-10, 10]^2.
    g = np.linspace(-10, 10, 11)
    X = np.array(np.meshgrid(g, g)).reshape(2, -1).T
    y = _sinc2(X)
    Xt = np.random.default_rng(0).uniform(-10, 10, (400, 2))
    lse_only = ANFIS.init(X, n_mfs=4)
    lse_only.fit(X, y, epochs=1)
    net = ANFIS.init(X, n_mfs=4)
    hist = net.fit(X, y, epochs=300, lr=0.05)
    rmse_test = np.sqrt(np.mean((net.predict(Xt) - _sinc2(Xt)) ** 2))
    rmse_lse = np.sqrt(np.mean((lse_only.predict(Xt) - _sinc2(Xt)) ** 2))
    assert rmse_test < 0.05
    # the premise (gradient) half of hybrid learning matters: well below least squares alone
    assert rmse_test < 0.5 * rmse_lse
    assert hist["train_rmse"][-1] <= hist["train_rmse"][0]


def test_one_input_exact_linear_and_round_trip() -> None:
    x = np.linspace(0, 1, 30)[:, None]
    net = ANFIS.init(x, n_mfs=2)
    net.fit(x, 3 * x[:, 0] - 1, epochs=5)
    np.testing.assert_allclose(net.predict(x), 3 * x[:, 0] - 1, atol=1e-4)
    again = ANFIS.from_arrays(net.to_arrays())
    np.testing.assert_allclose(again.predict(x), net.predict(x), atol=1e-12)
    assert net.n_rules == 2


def test_grid_partition_rule_count_and_bad_input() -> None:
    X = np.random.default_rng(1).random((20, 3))
    net = ANFIS.init(X, n_mfs=3)
    assert net.n_rules == 27 and net.consequents.shape == (27, 4)
    with pytest.raises(ValueError, match=r"X: expected shape \(N, 3\)"):
        net.predict(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="NaN"):
        net.predict(np.full((1, 3), np.nan))
    with pytest.raises(ValueError, match="y: expected 20 finite"):
        net.fit(X, np.zeros(5))
