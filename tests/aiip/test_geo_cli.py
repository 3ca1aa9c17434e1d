"""``comets match``, ``comets stabilize`` and ``comets mosaic`` on generated images."""

from __future__ import annotations

import json

import cv2
import numpy as np

from aiip.homography import corner_error
from aiip.synthetic_motion import camera_sequence, textured_ground
from deploy.cli import main


def test_match_prints_json_with_h_matches_inliers(tmp_path, capsys) -> None:
    ground = textured_ground(640, 480, seed=1, rgb=True)
    H = np.array([[0.98, -0.03, 12.0], [0.02, 1.01, -8.0], [1e-5, 2e-5, 1.0]])
    cv2.imwrite(str(tmp_path / "a.png"), ground[..., ::-1])
    cv2.imwrite(str(tmp_path / "b.png"), cv2.warpPerspective(ground, H, (640, 480))[..., ::-1])
    assert main(["match", str(tmp_path / "a.png"), str(tmp_path / "b.png"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {"H", "matches", "inliers"}
    assert out["matches"] >= out["inliers"] > 50
    assert corner_error(np.array(out["H"]), H, 640, 480) < 1.0
    assert main(["match", str(tmp_path / "a.png"), str(tmp_path / "b.png")]) == 0
    assert "inliers" in capsys.readouterr().out
    assert main(["match", str(tmp_path / "a.png"), str(tmp_path / "missing.png")]) == 2


def test_stabilize_folder_and_video_print_psnr(tmp_path, capsys) -> None:
    seq = camera_sequence(12, seed=2, rgb=True)
    folder = tmp_path / "frames"
    folder.mkdir()
    for i, f in enumerate(seq.frames):
        cv2.imwrite(str(folder / f"{i:03d}.png"), f[..., ::-1])
    assert main(["stabilize", str(folder), "--out", str(tmp_path / "out")]) == 0
    text = capsys.readouterr().out
    before = float(text.split("PSNR before:")[1].split("dB")[0])
    after = float(text.split("PSNR after:")[1].split("dB")[0])
    assert after > before + 10
    assert len(list((tmp_path / "out").glob("*.png"))) == 12
    # a video in, a video out
    video = tmp_path / "in.avi"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10, (384, 287))
    for f in seq.frames:
        w.write(f[..., ::-1])
    w.release()
    assert main(["stabilize", str(video), "--out", str(tmp_path / "out.avi")]) == 0
    assert (tmp_path / "out.avi").stat().st_size > 0
    assert "PSNR after" in capsys.readouterr().out
    assert main(["stabilize", str(tmp_path / "nothing.mp4"), "--out", str(tmp_path / "x")]) == 2
    cv2.imwrite(str(folder / "999.png"), np.zeros((50, 60, 3), np.uint8))  # another size
    assert main(["stabilize", str(folder), "--out", str(tmp_path / "out2")]) == 2
    assert "frame 12" in capsys.readouterr().err


def test_mosaic_writes_an_image(tmp_path, capsys) -> None:
    ground = textured_ground(700, 400, seed=3, rgb=True)
    paths = []
    for i, x in enumerate((0, 300)):
        p = tmp_path / f"v{i}.png"
        cv2.imwrite(str(p), ground[:, x : x + 400, ::-1])
        paths.append(str(p))
    assert main(["mosaic", *paths, "--out", str(tmp_path / "m.png")]) == 0
    img = cv2.imread(str(tmp_path / "m.png"))
    assert abs(img.shape[1] - 700) <= 4 and abs(img.shape[0] - 400) <= 4
    assert "mosaic" in capsys.readouterr().out
