from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from comets_core.frames import pinhole_K
from comets_core.messages import CameraInfo, Frame
from uav_sim.recorded import RecordedFrames, RecordingError, read_pose_log

CAM = CameraInfo(kind="visual", width=64, height=48, K=pinhole_K(64, 48, 1.0), dist=np.zeros(5))
HEADER = "t,e,n,u,roll_deg,pitch_deg,yaw_deg,pan_deg,tilt_deg"


def _log(tmp_path, rows, header=HEADER):
    p = tmp_path / "poses.csv"
    p.write_text(header + "\n" + "\n".join(rows) + "\n")
    return p


def _images(n, seed=0):
    # Smooth colour fields (JPEG's 4:2:0 chroma would wreck per-pixel noise).
    rng = np.random.default_rng(seed)
    small = [rng.integers(0, 255, (3, 4, 3), dtype=np.uint8) for _ in range(n)]
    return [cv2.resize(s, (64, 48), interpolation=cv2.INTER_LINEAR) for s in small]


def test_folder_with_frame_column(tmp_path):
    folder = tmp_path / "imgs"
    folder.mkdir()
    for k, img in enumerate(_images(3)):
        cv2.imwrite(str(folder / f"img{k}.png"), img)
    log = _log(
        tmp_path,
        [f"{10 + k},{k},0,50,0,0,{90 * k},0,-30,img{k}.png" for k in range(3)],
        HEADER + ",frame",
    )
    frames = list(RecordedFrames(folder, log, CAM, uav="heliv", quality=90))
    assert [f.t for f in frames] == [10.0, 11.0, 12.0]
    f = Frame.from_dict(frames[2].to_dict())
    assert f.uav == "heliv" and f.cam == "visual" and f.quality == 90
    assert np.allclose(f.pose.position, [2, 0, 50])
    assert f.pose.attitude[2] == pytest.approx(math.radians(180.0) - 2 * math.pi) or (
        f.pose.attitude[2] == pytest.approx(math.pi)
    )
    assert f.pose.tilt == pytest.approx(math.radians(-30))
    assert np.allclose(np.sqrt(np.diag(f.pose.cov))[:3], 0.5)
    # RGB inside, as the simulator sends it (the PNG on disk is BGR).
    back = cv2.cvtColor(
        cv2.imdecode(np.frombuffer(f.jpeg, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB
    )
    ref = cv2.cvtColor(cv2.imread(str(folder / "img2.png")), cv2.COLOR_BGR2RGB)
    assert np.abs(back.astype(int) - ref).mean() < 4


def test_video_with_interpolated_poses(tmp_path):
    path = tmp_path / "v.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (64, 48))
    # OpenCV's own AVI/MJPG writer needs no codec library: every build has it
    assert writer.isOpened(), "OpenCV could not open an MJPG writer"
    for img in _images(6):
        writer.write(img)
    writer.release()
    log = _log(tmp_path, ["0.0,0,0,100,0,0,170,0,-90", "1.0,10,0,100,0,0,-170,0,-90"])
    frames = list(RecordedFrames(path, log, CAM))
    assert len(frames) == 6
    assert [round(f.t, 3) for f in frames] == [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]
    assert frames[5].pose.position[0] == pytest.approx(5.0)
    # Yaw interpolates across ±180° the short way: 170° -> 180° at t = 0.5.
    assert abs(abs(frames[5].pose.attitude[2]) - math.pi) < 1e-6


def test_bad_logs_are_named(tmp_path):
    with pytest.raises(RecordingError, match="missing column.*yaw_deg"):
        read_pose_log(_log(tmp_path, ["0,0,0,0,0,0"], "t,e,n,u,roll_deg,pitch_deg"))
    with pytest.raises(RecordingError, match=r"row 3: e='x'"):
        read_pose_log(_log(tmp_path, ["0,0,0,0,0,0,0,0,0", "1,x,0,0,0,0,0,0,0"]))
    with pytest.raises(RecordingError, match="strictly increasing"):
        read_pose_log(_log(tmp_path, ["1,0,0,0,0,0,0,0,0", "1,0,0,0,0,0,0,0,0"]))
    folder = tmp_path / "empty"
    folder.mkdir()
    log = _log(tmp_path, ["0,0,0,0,0,0,0,0,0", "1,0,0,0,0,0,0,0,0"])
    with pytest.raises(RecordingError, match="no images"):
        list(RecordedFrames(folder, log, CAM))
    cv2.imwrite(str(folder / "a.png"), np.zeros((10, 10, 3), np.uint8))
    with pytest.raises(RecordingError, match="does not match"):
        list(RecordedFrames(folder, log, CAM, fps=1.0))
