"""The mission report draws every figure from a history and links them in report.html."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from deploy.report import AlarmSample, GridSnapshot, MissionHistory, write_report


def _history() -> MissionHistory:
    rng = np.random.default_rng(0)
    h = MissionHistory(true_fires=[np.array([100.0, 150.0, 200.0])])
    for k in range(5):
        h.grids.append(GridSnapshot(10.0 * k, rng.random((40, 31)), (0.0, 0.0), 10.0))
        h.add_pose("marvin", np.array([10.0 * k, 5.0 * k, 240.0]))
        h.add_alarm(
            1,
            AlarmSample(
                10.0 * k,
                np.array([101, 151, 200.0]),
                np.eye(3) / (k + 1),
                0.5 + 0.1 * k,
                "tentative",
            ),
        )
    h.add_alarm(2, AlarmSample(20.0, np.array([30, 40, 200.0]), np.eye(3) * 4, 0.1, "discarded"))
    h.frames.append(("heliv/ir t=30", rng.integers(0, 255, (24, 32, 3), dtype=np.uint8)))
    h.mosaic = rng.integers(0, 255, (50, 80, 3), dtype=np.uint8)
    return h


def test_report_writes_figures_and_html(tmp_path: Path) -> None:
    summary = {
        "scenario": "lousa",
        "seed": 1,
        "true_fires": [[100.0, 150.0, 200.0]],
        "alarms": [
            {
                "id": 1,
                "status": "confirmed",
                "p": 0.95,
                "position": [101, 151, 200],
                "std": [0.5, 0.5, 1.0],
                "error_m": 1.41,
                "sources": ["heliv/ir"],
            },
            {
                "id": 2,
                "status": "discarded",
                "p": 0.1,
                "position": [30, 40, 200],
                "std": [2, 2, 2],
                "error_m": None,
                "sources": ["marvin/firesensor"],
            },
        ],
        "sim_time_s": 600.0,
        "wall_time_s": 30.0,
    }
    page = write_report(tmp_path, summary, _history(), ["heliv_stabilized.mp4"])
    text = page.read_text()
    for name in ("grid.png", "alarm_map.png", "timeline.png", "frames.png", "mosaic.png"):
        assert (tmp_path / name).stat().st_size > 1000, name
        assert name in text
    assert "confirmed" in text and "heliv_stabilized.mp4" in text and "1.41" in text


def test_report_without_grids_or_frames(tmp_path: Path) -> None:
    page = write_report(tmp_path, {"alarms": []}, MissionHistory(), [])
    assert "grid.png" not in page.read_text()
    assert (tmp_path / "alarm_map.png").exists()
