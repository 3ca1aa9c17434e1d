"""Camera files: the one format ``comets calibrate`` writes and ``comets aiip --camera`` and
``comets sim --camera`` read (comets_core/camera_file.py)."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from comets_core.camera_file import load_camera, save_camera
from comets_core.config import ConfigError
from comets_core.frames import pinhole_K
from comets_core.messages import CameraInfo
from deploy.cli import main
from tests.aiip.test_geo_calibration import _boards


def test_calibrate_writes_what_aiip_reads(tmp_path: Path, capsys) -> None:
    paths = []
    for i, img in enumerate(_boards(4, seed=1)):
        cv2.imwrite(str(tmp_path / f"board{i}.png"), img)
        paths.append(str(tmp_path / f"board{i}.png"))
    cam_file = tmp_path / "camera.toml"
    assert main(["calibrate", *paths, "--square", "0.03", "--out", str(cam_file)]) == 0
    calibrated = load_camera(cam_file)
    assert calibrated.width == 640 and abs(calibrated.K[0, 0] - 610.0) < 12
    # comets aiip reads it: the boards as a recorded flight, one pose per image
    poses = tmp_path / "poses.csv"
    rows = [f"{k}.0,0,0,100,0,0,0,0,-90,board{k}.png" for k in range(len(paths))]
    poses.write_text(
        "t,e,n,u,roll_deg,pitch_deg,yaw_deg,pan_deg,tilt_deg,frame\n" + "\n".join(rows)
    )
    capsys.readouterr()
    code = main(
        ["aiip", "--frames", str(tmp_path), "--poses", str(poses), "--camera", str(cam_file)]
    )
    out = capsys.readouterr().out
    assert code == 0 and f"{len(paths)} frames" in out, out


def test_round_trip_is_exact(tmp_path: Path) -> None:
    K = pinhole_K(320, 240, math.radians(37.3))
    K[0, 1] = 0.25
    mount = cv2.Rodrigues(np.array([0.1, -0.2, 0.3]))[0]
    cam = CameraInfo(
        "ir",
        320,
        240,
        K,
        np.array([-0.18, 0.05, 1e-4, -2e-5, 0.0]),
        mount,
        np.array([0.1, 0.0, -0.3]),
    )
    save_camera(tmp_path / "c.toml", cam)
    back = load_camera(tmp_path / "c.toml")
    for name in ("K", "dist", "mount", "mount_offset"):
        assert np.array_equal(getattr(back, name), getattr(cam, name)), name
    assert (back.kind, back.width, back.height) == ("ir", 320, 240)


@pytest.mark.parametrize(
    ("body", "needle"),
    [
        ("width = 320\nheight = 240\nhfov_deg = 40.0\nfocal = 3\n", "unknown key 'focal'"),
        ("width = 320\n", "missing key 'height'"),
        ("width = 320\nheight = 240\nfx = 300.0\n", "missing: fy, cx, cy"),
        ('kind = "radar"\nwidth = 32\nheight = 24\nhfov_deg = 40.0\n', "kind"),
        ("width = 320\nheight = 240\nhfov_deg = 40.0\ndist = [0.1]\n", "dist"),
    ],
)
def test_bad_camera_file_names_the_key(tmp_path: Path, body: str, needle: str) -> None:
    p = tmp_path / "cam.toml"
    p.write_text(body)
    with pytest.raises(ConfigError, match=None) as err:
        load_camera(p)
    assert str(p) in str(err.value) and needle in str(err.value), err.value


def test_hfov_camera_and_commands_exit_2_on_a_bad_file(tmp_path: Path, capsys) -> None:
    p = tmp_path / "cam.toml"
    p.write_text('kind = "ir"\nwidth = 320\nheight = 240\nhfov_deg = 40.0\n')
    assert load_camera(p).K[0, 2] == pytest.approx(159.5)
    p.write_text("width = 320\nheight = 240\nhfov = 40.0\n")
    poses = tmp_path / "p.csv"
    poses.write_text("t,e,n,u,roll_deg,pitch_deg,yaw_deg\n0,0,0,100,0,0,0\n1,1,0,100,0,0,0\n")
    for argv in (
        ["aiip", "--frames", str(tmp_path), "--poses", str(poses), "--camera", str(p)],
        [
            "sim",
            "--connect",
            "tcp/127.0.0.1:9",
            "--replay",
            str(tmp_path),
            "--poses",
            str(poses),
            "--camera",
            str(p),
        ],
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "unknown key 'hfov'" in err and str(p) in err, err
