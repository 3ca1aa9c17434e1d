"""Message round trips and the errors that name a bad field."""

from __future__ import annotations

import numpy as np
import pytest

from comets_core.messages import (
    Alarm,
    FireMeasure,
    Measures,
    MessageError,
    Pose,
    Task,
)


def _pose() -> Pose:
    return Pose(
        t=1.5,
        uav="heliv",
        position=np.array([10.0, 20.0, 230.0]),
        attitude=np.zeros(3),
        pan=0.1,
        tilt=-0.8,
        cov=np.eye(8) * 0.01,
    )


def test_pose_round_trip() -> None:
    pose = Pose.from_dict(_pose().to_dict())
    assert pose.uav == "heliv" and pose.true_position is None
    np.testing.assert_array_equal(pose.position, [10.0, 20.0, 230.0])


@pytest.mark.parametrize(
    ("field", "value", "reason"),
    [
        ("position", [1.0, np.nan, 2.0], "position: contains NaN"),
        ("position", [1.0, 2.0], "position: expected shape (3,)"),
        ("cov", -np.eye(8), "cov: covariance not positive-definite"),
        ("cov", np.eye(8) + np.triu(np.ones((8, 8)), 1), "cov: covariance not symmetric"),
        ("t", float("inf"), "t: not finite"),
        ("uav", "", "uav: expected a non-empty string"),
    ],
)
def test_pose_rejects_bad_fields(field: str, value: object, reason: str) -> None:
    d = _pose().to_dict()
    d[field] = value
    with pytest.raises(MessageError, match=reason.replace("(", r"\(").replace(")", r"\)")):
        Pose.from_dict(d)


def test_missing_field_is_named() -> None:
    d = _pose().to_dict()
    del d["tilt"]
    with pytest.raises(MessageError, match="missing field 'tilt'"):
        Pose.from_dict(d)


def test_measures_and_alarm_round_trip() -> None:
    m = FireMeasure(np.array([1.0, 2.0, 3.0]), np.eye(3), np.array([100.0, 50.0]), 12.0)
    ms = Measures.from_dict(Measures(2.0, "heliv", "ir", 7, 0.95, 0.05, (m,)).to_dict())
    assert ms.measures[0].area_px == 12.0
    alarm = Alarm(3, 2.0, m.position, m.cov, 0.5, "tentative", ("marvin/firesensor",), 1)
    assert Alarm.from_dict(alarm.to_dict()).sources == ("marvin/firesensor",)
    bad = alarm.to_dict() | {"status": "maybe"}
    with pytest.raises(MessageError, match="status: 'maybe' not one of"):
        Alarm.from_dict(bad)
    with pytest.raises(MessageError, match="pd: probability 1.5 outside"):
        Measures.from_dict(ms.to_dict() | {"pd": 1.5})


def test_task_defaults() -> None:
    task = Task.from_dict({"t": 0.0, "uav": "marvin", "kind": "search"})
    assert task.waypoints.shape == (0, 3) and task.target is None


def test_image_channel_messages_round_trip_and_refuse_bad_fields() -> None:
    from comets_core.messages import CHECKS, ChannelCommand, ChannelStatus, FrameAck

    ack = FrameAck(t=3.5, uav="heliv", cam="ir", frame_seq=7, bytes=4100)
    assert FrameAck.from_dict(ack.to_dict()) == ack
    status = ChannelStatus(
        t=9.0, uav="heliv", cam="visual", state="cannot_carry", quality=70, scale=0.5,
        crop=0.6, period=2.0, floor=70, goodput=3500.0, delay_p95=1.2,
    )  # fmt: skip
    assert ChannelStatus.from_dict(status.to_dict()) == status
    cmd = ChannelCommand(t=9.5, uav="heliv", cam="visual", max_period=4.0)
    assert ChannelCommand.from_dict(cmd.to_dict()) == cmd
    bad = [
        (FrameAck, {**ack.to_dict(), "bytes": -1}, "bytes"),
        (FrameAck, {**ack.to_dict(), "t": float("nan")}, "t"),
        (ChannelStatus, {**status.to_dict(), "state": "fine"}, "state"),
        (ChannelStatus, {**status.to_dict(), "quality": 0}, "quality"),
        (ChannelStatus, {**status.to_dict(), "scale": 1.5}, "scale"),
        (ChannelCommand, {**cmd.to_dict(), "max_period": 0.0}, "max_period"),
    ]
    for cls, d, name in bad:
        with pytest.raises(MessageError, match=name):
            cls.from_dict(d)
    patterns = dict(CHECKS)
    assert patterns["aiip/*/*/frame_ack"] is FrameAck
    assert patterns["uav/*/cam/*/channel"] is ChannelStatus
    assert patterns["control/channel/*/*"] is ChannelCommand


def test_pose_packs_its_covariance_without_loss() -> None:
    from comets_core.messages import pack_covariance

    diag = _pose().to_dict()
    assert np.asarray(diag["cov"]).shape == (8,)  # a diagonal C_s: its diagonal only
    full = np.eye(8) * 0.01
    full[0, 1] = full[1, 0] = 0.002
    d = Pose(**{**_pose().__dict__, "cov": full}).to_dict()
    assert np.asarray(d["cov"]).shape == (36,)  # the upper triangle
    np.testing.assert_array_equal(Pose.from_dict(d).cov, full)
    np.testing.assert_array_equal(Pose.from_dict(diag).cov, np.eye(8) * 0.01)
    np.testing.assert_array_equal(pack_covariance(np.eye(3)), np.ones(3))
    truth = Pose(
        **{
            **_pose().__dict__,
            "true_position": np.zeros(3),
            "true_attitude": np.zeros(3),
            "true_pan": 0.0,
            "true_tilt": 0.0,
        }
    )
    assert "true_position" in truth.to_dict() and "true_position" not in truth.to_dict(False)
    with pytest.raises(MessageError, match="cov: expected shape"):
        Pose.from_dict(diag | {"cov": np.ones(7)})


def test_frame_without_truth_leaves_the_mask_and_true_pose_out() -> None:
    from comets_core.messages import Frame
    from uav_sim.vehicles import vehicle_model

    info = vehicle_model("heliv").camera("ir").info
    pose = Pose(
        **{
            **_pose().__dict__,
            "true_position": np.zeros(3),
            "true_attitude": np.zeros(3),
            "true_pan": 0.0,
            "true_tilt": 0.0,
        }
    )
    f = Frame(1.5, "heliv", "ir", b"\xff\xd8\xff\xd9", 40, info, pose, truth_mask=b"\x89PNG")
    full, sent = f.to_dict(), f.to_dict(truth=False)
    assert "truth_mask" in full and "true_position" in full["pose"]
    assert "truth_mask" not in sent and "true_position" not in sent["pose"]
    back = Frame.from_dict(sent)
    assert back.truth_mask is None and back.pose.true_position is None and back.quality == 40
