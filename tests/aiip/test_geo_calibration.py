"""Calibration (Zhang) on rendered chessboards, camera files, and the ``comets calibrate`` CLI."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from aiip.calibration import calibrate_chessboard
from comets_core import frames
from comets_core.camera_file import load_camera, save_camera
from comets_core.messages import CameraInfo
from deploy.cli import main

K_TRUE = np.array([[610.0, 0, 322.0], [0, 605.0, 236.0], [0, 0, 1]])
DIST_TRUE = np.array([-0.18, 0.05, 0.0, 0.0, 0.0])
PATTERN, SQUARE = (9, 6), 0.03


def render_board(rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    """Ray-trace a chessboard through the distorted camera (board frame → camera: R, t)."""
    R = cv2.Rodrigues(rvec)[0]
    v, u = np.mgrid[0:480, 0:640]
    d = frames.pixel_rays(
        np.column_stack([u.ravel(), v.ravel()]).astype(float), np.eye(3), K_TRUE, DIST_TRUE
    )
    n = R[:, 2]
    s = (n @ tvec) / (d @ n)
    Xb = (s[:, None] * d - tvec) @ R  # camera → board coordinates
    cols, rows = PATTERN
    x, y = Xb[:, 0] / SQUARE, Xb[:, 1] / SQUARE
    on_board = (x > -1) & (x < cols) & (y > -1) & (y < rows) & (s > 0)
    black = ((np.floor(x) + np.floor(y)) % 2 == 0) & on_board
    img = np.where(black, 20, 235).astype(np.uint8).reshape(480, 640)
    return cv2.GaussianBlur(img, (0, 0), 0.8)


def _boards(n: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = []
    centre = np.array([(PATTERN[0] - 1) * SQUARE / 2, (PATTERN[1] - 1) * SQUARE / 2, 0])
    for _ in range(n):
        rvec = rng.uniform(-0.6, 0.6, 3)
        rvec[2] = rng.uniform(-0.3, 0.3)
        R = cv2.Rodrigues(rvec)[0]
        t = np.array([rng.uniform(-0.12, 0.12), rng.uniform(-0.09, 0.09), rng.uniform(0.4, 0.6)])
        out.append(render_board(rvec, t - R @ centre))
    return out


def test_calibration_recovers_the_intrinsics() -> None:
    cal = calibrate_chessboard(_boards(8), PATTERN, SQUARE)
    assert len(cal.used) >= 6
    assert cal.rms_px < 0.5
    np.testing.assert_allclose(np.diag(cal.camera.K)[:2], np.diag(K_TRUE)[:2], rtol=0.01)
    # the principal point is the weakest-determined parameter with few boards
    np.testing.assert_allclose(cal.camera.K[:2, 2], K_TRUE[:2, 2], atol=5.0)
    assert cal.camera.dist[0] == pytest.approx(DIST_TRUE[0], abs=0.03)


def test_calibrate_cli_writes_a_camera_file(tmp_path, capsys) -> None:
    paths = []
    for i, img in enumerate(_boards(4, seed=1)):
        p = tmp_path / f"board{i}.png"
        cv2.imwrite(str(p), img)
        paths.append(str(p))
    out = tmp_path / "camera.toml"
    assert (
        main(["calibrate", *paths, "--pattern", "9x6", "--square", "0.03", "--out", str(out)]) == 0
    )
    cam = load_camera(out)
    assert isinstance(cam, CameraInfo) and cam.width == 640
    assert abs(cam.K[0, 0] - 610.0) < 12
    assert "RMS" in capsys.readouterr().out
    assert main(["calibrate", paths[0], "--pattern", "9x6", "--out", str(out)]) == 1
    assert main(["calibrate", paths[0], "--pattern", "nine", "--out", str(out)]) == 2


def test_camera_file_round_trip(tmp_path) -> None:
    cam = CameraInfo("ir", 320, 240, frames.pinhole_K(320, 240, 0.8), np.array([0.1, 0, 0, 0, 0]))
    save_camera(tmp_path / "c.toml", cam)
    back = load_camera(tmp_path / "c.toml")
    np.testing.assert_allclose(back.K, cam.K)
    assert back.kind == "ir"
    (tmp_path / "bad.toml").write_text("width = [")
    with pytest.raises(ValueError, match="TOML"):
        load_camera(tmp_path / "bad.toml")
