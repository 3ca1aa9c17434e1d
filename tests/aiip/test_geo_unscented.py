"""aiip.unscented: identical to filterpy's reference UT, exact on linear maps, SPD by design."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from filterpy.kalman import MerweScaledSigmaPoints
from filterpy.kalman import unscented_transform as fp_ut

from aiip.unscented import merwe_weights, sigma_points, unscented_transform


def _f(x: np.ndarray) -> np.ndarray:
    # a smooth non-linear map R^n -> R^3, vectorized over rows
    return np.column_stack(
        [np.sin(x[:, 0]) * x[:, 1], np.exp(0.3 * x[:, 2]) + x[:, 0] ** 2, x.sum(axis=1) ** 2]
    )


def _random_spd(rng: np.random.Generator, n: int) -> np.ndarray:
    A = rng.normal(size=(n, n))
    return A @ A.T + 0.1 * np.eye(n)


@pytest.mark.parametrize(
    ("alpha", "beta", "kappa"), [(1.0, 2.0, 0.0), (0.5, 2.0, 1.0), (1e-3, 2.0, 0.0)]
)
def test_identical_to_filterpy_reference(alpha: float, beta: float, kappa: float) -> None:
    rng = np.random.default_rng(0)
    for n in (3, 5, 11):
        mean = rng.normal(size=n)
        cov = _random_spd(rng, n) * 0.05
        pts = MerweScaledSigmaPoints(n, alpha=alpha, beta=beta, kappa=kappa)
        sig = pts.sigma_points(mean, cov)
        ref_mean, ref_cov = fp_ut(np.array([_f(s[None])[0] for s in sig]), pts.Wm, pts.Wc)
        sp = sigma_points(mean, cov, alpha, beta, kappa)
        np.testing.assert_allclose(sp.points, sig, rtol=0, atol=1e-12)
        np.testing.assert_allclose(sp.wm, pts.Wm, rtol=1e-12)
        np.testing.assert_allclose(sp.wc, pts.Wc, rtol=1e-12)
        m, c = unscented_transform(_f, mean, cov, alpha, beta, kappa)
        scale = max(1.0, float(np.max(np.abs(ref_cov))))
        np.testing.assert_allclose(m, ref_mean, rtol=0, atol=1e-9 * max(1, np.abs(ref_mean).max()))
        np.testing.assert_allclose(c, ref_cov, rtol=0, atol=1e-9 * scale)


def test_exported_from_the_package() -> None:
    # in a fresh interpreter: under pytest, tests/aiip may shadow the name ``aiip``
    code = (
        "import aiip, aiip.unscented as u; assert aiip.unscented_transform is u.unscented_transform"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=Path(__file__).parents[2])


def test_exact_for_linear_maps() -> None:
    rng = np.random.default_rng(1)
    A, b = rng.normal(size=(4, 6)), rng.normal(size=4)
    mean, cov = rng.normal(size=6), _random_spd(rng, 6)
    m, c = unscented_transform(lambda x: x @ A.T + b, mean, cov)
    np.testing.assert_allclose(m, A @ mean + b, atol=1e-10)
    np.testing.assert_allclose(c, A @ cov @ A.T, atol=1e-9)


def test_default_weights_are_non_negative_so_cov_is_psd() -> None:
    for n in range(1, 15):
        wm, wc = merwe_weights(n, 1.0, 2.0, 0.0)
        assert np.all(wc >= 0) and wm.sum() == pytest.approx(1.0)
    # the classic small alpha gives a huge negative centre weight (why it is not the default)
    _, wc = merwe_weights(11, 1e-3, 2.0, 0.0)
    assert wc[0] < -1e5
    rng = np.random.default_rng(2)
    for _ in range(50):
        mean, cov = rng.normal(size=5), _random_spd(rng, 5)
        _, c = unscented_transform(_f, mean, cov)
        assert np.linalg.eigvalsh(c).min() >= -1e-9 * np.abs(c).max()


def test_semi_definite_input_is_accepted() -> None:
    cov = np.diag([1.0, 0.0, 2.0])
    m, c = unscented_transform(lambda x: x, np.zeros(3), cov)
    np.testing.assert_allclose(c, cov, atol=1e-12)


def test_bad_inputs_are_named() -> None:
    with pytest.raises(ValueError, match="cov"):
        unscented_transform(lambda x: x, np.zeros(3), np.eye(2))
    with pytest.raises(ValueError, match="symmetric"):
        unscented_transform(lambda x: x, np.zeros(2), np.array([[1.0, 0.5], [0.0, 1.0]]))
    with pytest.raises(ValueError, match="semi-definite"):
        unscented_transform(lambda x: x, np.zeros(2), np.diag([1.0, -1.0]))
    with pytest.raises(ValueError, match="f: returned"):
        unscented_transform(lambda x: x[:3], np.zeros(2), np.eye(2))
