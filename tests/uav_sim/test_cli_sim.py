from __future__ import annotations

from deploy.cli import main


def test_sim_list_and_bad_scenario(capsys):
    assert main(["sim", "--list"]) == 0
    assert "lousa" in capsys.readouterr().out
    assert main(["sim", "--sweep", "--scenario", "atlantis"]) == 2
    assert "no scenario" in capsys.readouterr().err


def test_sim_replay_publishes_recorded_frames(tmp_path):
    import time

    import cv2
    import numpy as np
    import pytest

    blackboard = pytest.importorskip("blackboard")
    folder = tmp_path / "imgs"
    folder.mkdir()
    for k in range(4):
        cv2.imwrite(str(folder / f"f{k}.png"), np.full((48, 64), 40 * k, np.uint8))
    poses = tmp_path / "p.csv"
    poses.write_text("t,e,n,u,roll_deg,pitch_deg,yaw_deg\n0,0,0,100,0,0,0\n10,10,0,100,0,0,0\n")
    cam = tmp_path / "cam.toml"
    cam.write_text('kind = "ir"\nwidth = 64\nheight = 48\nhfov_deg = 40.0\n')
    router, eps = blackboard.open_router()
    try:
        with blackboard.Blackboard.open("rp", "watcher", mode="client", connect=tuple(eps)) as obs:
            watch = obs.replicate("uav/heliv/cam/ir/frame")
            rc = main(
                [
                    "sim",
                    "--mission",
                    "rp",
                    "--connect",
                    eps[0],
                    "--replay",
                    str(folder),
                    "--poses",
                    str(poses),
                    "--camera",
                    str(cam),
                    "--speed",
                    "50",
                    "--fps",
                    "1",
                ]
            )
            assert rc == 0
            end = time.monotonic() + 5
            while time.monotonic() < end:
                rec = obs.read("uav/heliv/cam/ir/frame")
                if rec is not None and rec.value["t"] >= 3.0:
                    break
                time.sleep(0.02)
            from comets_core.messages import Frame

            f = Frame.from_dict(obs.read("uav/heliv/cam/ir/frame").value)
            assert f.t == 3.0 and f.camera.kind == "ir"  # frame k at k / 1 fps (folder)
            watch.close()
    finally:
        router.close()
