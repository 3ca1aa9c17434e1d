"""``comets aiip`` on a recorded flight: rendered frames saved as images plus a pose log."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from comets_core.camera_file import save_camera
from comets_core.messages import Task
from deploy.cli import main
from uav_sim.world import World


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, np.ndarray]:
    """Heliv's IR frames of the lousa fire, as a folder of PNGs with a pose-log CSV."""
    root = tmp_path_factory.mktemp("flight")
    world = World("lousa", seed=5, cameras={"heliv/ir"})
    fire = world.fire_positions()[0]
    world.set_task(
        Task(
            0.0,
            "heliv",
            "goto_view",
            np.array([[fire[0] - 60, fire[1] - 40, fire[2] + 50]]),
            target=fire,
        )
    )
    frames = []
    for _ in range(130):
        frames += world.step(1.0).frames
    (root / "imgs").mkdir()
    rows = ["t,e,n,u,roll_deg,pitch_deg,yaw_deg,pan_deg,tilt_deg,frame"]
    for k, f in enumerate(frames[-5:]):
        img = cv2.imdecode(np.frombuffer(f.jpeg, np.uint8), cv2.IMREAD_GRAYSCALE)
        cv2.imwrite(str(root / "imgs" / f"f{k:02d}.png"), img)
        p = f.pose
        deg = [math.degrees(a) for a in (*p.attitude, p.pan, p.tilt)]
        rows.append(
            f"{f.t},{p.position[0]},{p.position[1]},{p.position[2]},"
            + ",".join(f"{d:.6f}" for d in deg)
            + f",f{k:02d}.png"
        )
    (root / "poses.csv").write_text("\n".join(rows) + "\n")
    save_camera(root / "ir.toml", frames[-1].camera)  # what comets calibrate writes
    return root, fire


def test_recorded_flight_gives_measures_at_the_fire(
    recording: tuple[Path, np.ndarray], capsys: pytest.CaptureFixture[str]
) -> None:
    root, fire = recording
    out = root / "m.jsonl"
    code = main(
        [
            "aiip",
            "--frames",
            str(root / "imgs"),
            "--poses",
            str(root / "poses.csv"),
            "--camera",
            str(root / "ir.toml"),
            "--scenario",
            "lousa",
            "--out",
            str(out),
            "--json",
        ]
    )
    assert code == 0
    captured = capsys.readouterr()
    assert "5 frames, 5 with fire measures, 0 rejected" in captured.err
    doc = json.loads(captured.out)  # stdout holds only the JSON document
    assert doc["frames"] == 5 and doc["with_fire"] == 5 and len(doc["results"]) == 5
    lines = [json.loads(x) for x in out.read_text().splitlines()]
    positions = np.array([m["position"] for line in lines for m in line["measures"]])
    assert np.all(np.hypot(*(positions[:, :2] - fire[:2]).T) < 6.0)


def test_missing_pose_log_is_a_clear_error(
    recording: tuple[Path, np.ndarray], capsys: pytest.CaptureFixture[str]
) -> None:
    root, _ = recording
    assert main(["aiip", "--frames", str(root / "imgs"), "--camera", str(root / "ir.toml")]) == 2
    assert "--frames needs --poses and --camera" in capsys.readouterr().err
