"""comets_core.validation: the one covariance check, and message checks on the blackboard."""

from __future__ import annotations

import numpy as np
import pytest

from blackboard.memory import MemoryBus
from comets_core.messages import POSE_STATE, MessageError, Pose, covariance, register_checks
from comets_core.validation import (
    SYMMETRY_RTOL,
    CovarianceError,
    check_covariance,
    is_semidefinite,
)


@pytest.mark.parametrize(
    "value, n, definite, message",
    [
        ([[1.0, 2.0], [2.0, 1.0]], 2, "positive", "covariance not positive-definite"),
        ([[1.0, 0.1], [0.0, 1.0]], 2, "positive", "covariance not symmetric"),
        (np.ones((2, 3)), None, "positive", "expected shape square, got (2, 3)"),
        (np.eye(3), 2, "any", "expected shape (2, 2), got (3, 3)"),
        ([[1.0, np.nan], [np.nan, 1.0]], 2, "any", "contains NaN or infinity"),
        ([["a", "b"], ["c", "d"]], 2, "any", "not numeric"),
        (-np.eye(2), 2, "semi", "covariance not positive semi-definite"),
    ],
)
def test_bad_covariances_are_named(value, n, definite, message):
    with pytest.raises(CovarianceError, match="pos_cov: ") as err:
        check_covariance(value, n, "pos_cov", definite=definite)
    assert message in str(err.value)
    assert isinstance(err.value, ValueError)


def test_tolerances_are_relative_to_the_matrix_scale():
    c = np.diag([1e6, 2e6])
    c[0, 1] = 1e6 * SYMMETRY_RTOL / 2  # within the tolerance at this scale
    assert check_covariance(c, 2, "c", definite="any").shape == (2, 2)
    c[0, 1] = 1e6 * SYMMETRY_RTOL * 4
    with pytest.raises(CovarianceError, match="not symmetric"):
        check_covariance(c, 2, "c", definite="any")
    zero_variance = np.diag([1.0, 0.0])  # semi-definite, not definite
    assert is_semidefinite(zero_variance)
    check_covariance(zero_variance, 2, "c", definite="semi")
    with pytest.raises(CovarianceError):
        check_covariance(zero_variance, 2, "c")


def test_messages_use_the_same_check():
    with pytest.raises(MessageError, match="cov: covariance not positive-definite"):
        covariance(-np.eye(3), 3, "cov")
    np.testing.assert_array_equal(covariance(np.eye(3), 3, "cov"), np.eye(3))


def _pose(cov: np.ndarray) -> dict:
    n = len(POSE_STATE)
    return Pose(
        t=1.0,
        uav="heliv",
        position=np.zeros(3),
        attitude=np.zeros(3),
        pan=0.0,
        tilt=-0.5,
        cov=cov if cov is not None else np.eye(n),
    ).to_dict()


def test_registered_checks_refuse_invalid_messages_on_their_keys():
    bus = MemoryBus()
    uav, dacle = bus.board("heliv"), bus.board("dacle")
    register_checks(dacle, ["uav/*/pose", "clock"])  # "clock" carries no message: no check
    register_checks(dacle, ["uav/*/pose"])  # once per board and key
    good = _pose(np.eye(8))
    bad = dict(good, cov=-np.eye(8))
    uav.write("uav/heliv/pose", good)
    assert dacle.read("uav/heliv/pose").seq == 1
    uav.write("uav/heliv/pose", bad)
    assert dacle.read("uav/heliv/pose").seq == 1  # the invalid pose never arrived
    assert dacle.stats()["rejected"] == {"validator": 1}
    uav.write("other/pose", bad)  # no check on a key that is not a message slot
    assert dacle.read("other/pose") is not None
    assert dacle._validators == [("uav/*/pose", Pose.from_dict)]
