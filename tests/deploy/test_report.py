"""The mission report draws every figure from a history and links them in report.html, and
the page works in a real browser (headless Chromium): videos play, no console errors."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from deploy.history import AlarmSample, GridSnapshot, MissionHistory, Terrain
from deploy.report import write_report
from deploy.video import write_h264

FRAME = {
    "kind": "local ENU (east, north, up), metres",
    "origin_utm": [564627.0, 4443961.0],
    "utm_zone": 29,
    "hemisphere": "N",
    "epsg": 32629,
}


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
    h.mosaic_gsd = 0.5
    yy, xx = np.mgrid[0:60, 0:50]
    h.terrain = Terrain(200 + 5 * np.sin(xx / 7.0) * np.cos(yy / 9.0), (-100.0, -100.0), 10.0)
    h.area = (-50.0, 250.0, -50.0, 250.0)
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
        "frame": FRAME,
    }
    history = _history()
    assert history.alarms[1][-1].status == "tentative"  # its last record, before the end
    page = write_report(tmp_path, summary, history, ["heliv_stabilized.mp4"])
    text = page.read_text()
    # the map labels the alarms with their final state, as the tables do
    assert (history.alarms[1][-1].status, history.alarms[1][-1].p) == ("confirmed", 0.95)
    assert history.alarms[2][-1].status == "discarded"
    for name in ("grid.png", "alarm_map.png", "timeline.png", "frames.png", "mosaic.png"):
        assert (tmp_path / name).stat().st_size > 1000, name
        assert name in text
    assert "confirmed" in text and "heliv_stabilized.mp4" in text and "1.41" in text
    # the confirmed fire in WGS84 and UTM (local 101, 151 from the zone-29 origin)
    assert "29N<br>564728.0 E<br>4444112.0 N" in text
    assert "40.144858, -8.240099" in text and "40°08'" in text
    assert "[[" not in text  # true fires as a table, not a raw list
    assert "confirm (p ≥ 0.9)" not in text  # labels are in the figure, the caption says it
    assert "confirms at p ≥ 0.9 and discards at p ≤ 0.2" in text


def _summary() -> dict:
    return {
        "scenario": "lousa",
        "seed": 1,
        "end": "observation done",
        "frame": FRAME,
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
            }
        ],
        "sim_time_s": 600.0,
        "wall_time_s": 30.0,
    }


def test_report_in_headless_chromium(tmp_path: Path) -> None:
    """Chromium loads report.html: the screenshot is taken, every video can play (H.264,
    readyState ≥ 2), and the page logs no error."""
    from tests.deploy.browser import check_page, chromium_path

    if chromium_path() is None:
        pytest.fail("chromium is not installed: apt-get install chromium (.ci/run does)")
    rng = np.random.default_rng(1)
    videos = []
    for name, size in (("stabilized_heliv_ir.mp4", (240, 320)), ("odd.mp4", (121, 161))):
        frames = [rng.integers(0, 255, (*size, 3), dtype=np.uint8) for _ in range(6)]
        videos.append(write_h264(tmp_path / name, frames, fps=2.0).name)
    for name in ("summary.json", "alarms.geojson", "recording.mcap"):
        (tmp_path / name).write_text("{}")
    page = write_report(tmp_path, _summary(), _history(), videos)
    result = check_page(page)
    (tmp_path / "screenshot.png").write_bytes(result.screenshot)
    assert result.screenshot[:8] == b"\x89PNG\r\n\x1a\n" and len(result.screenshot) > 10_000
    assert result.title == "COMETS-PS mission lousa"
    assert len(result.video_states) == 2
    for state in result.video_states:
        assert state["error"] is None and state["readyState"] >= 2, state
        assert state["width"] > 0 and state["height"] > 0
    assert result.errors == []


def test_importing_the_report_leaves_matplotlib_alone() -> None:
    code = (
        "import sys, matplotlib; raw = lambda: dict.__getitem__(matplotlib.rcParams, 'backend'); "
        "before = raw(); import deploy.report; "
        "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'; "
        "assert raw() == before, 'backend changed'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_report_without_grids_or_frames(tmp_path: Path) -> None:
    page = write_report(tmp_path, {"alarms": []}, MissionHistory(), [])
    assert "grid.png" not in page.read_text()
    assert (tmp_path / "alarm_map.png").exists()


def test_the_monitor_encodes_stabilized_videos_as_frames_come(tmp_path: Path) -> None:
    """A long mission's stabilized frames are encoded one at a time (the soak found them all
    kept in memory); without a video folder none is kept at all."""
    from types import SimpleNamespace

    import av
    import cv2

    from deploy.monitor import MissionMonitor
    from uav_sim.scenario import load_scenario

    rng = np.random.default_rng(2)
    jpeg = cv2.imencode(".jpg", rng.integers(0, 255, (240, 320, 3), dtype=np.uint8))[1]
    frame = SimpleNamespace(value={"uav": "heliv", "cam": "ir", "jpeg": jpeg.tobytes()})
    scenario = load_scenario("lousa")
    monitor = MissionMonitor(scenario, [], video_dir=tmp_path)
    idle = MissionMonitor(scenario, [])
    for _ in range(7):
        monitor._on_stabilized(frame)
        idle._on_stabilized(frame)
    assert monitor.videos["heliv_ir"].frames == 7 and idle.videos == {}
    assert monitor._write_videos() == ["stabilized_heliv_ir.mp4"]
    with av.open(str(tmp_path / "stabilized_heliv_ir.mp4")) as box:
        assert sum(1 for _ in box.decode(video=0)) == 7


def test_a_long_mission_history_stays_bounded_and_keeps_its_status_changes() -> None:
    from deploy.history import ALARM_SAMPLES_KEPT, GRIDS_KEPT, AlarmSample, thin_history

    h = MissionHistory()
    for k in range(5 * GRIDS_KEPT):
        h.add_grid(GridSnapshot(10.0 * k, np.zeros((2, 2)), (0.0, 0.0), 10.0))
    assert len(h.grids) <= GRIDS_KEPT and h.grids[0].t == 0.0
    assert h.grids[-1].t == 10.0 * (5 * GRIDS_KEPT - 1)  # the whole mission, coarser
    n = 3 * ALARM_SAMPLES_KEPT
    for k in range(n):
        status = "confirmed" if k >= 1001 else "tentative"  # an odd index: thinned but kept
        h.add_alarm(1, AlarmSample(float(k), np.zeros(3), np.eye(3), 0.5, status))
    samples = h.alarms[1]
    assert len(samples) <= ALARM_SAMPLES_KEPT
    assert next(s.t for s in samples if s.status == "confirmed") == 1001.0
    xs = list(range(5))
    thin_history(xs, cap=5)
    assert xs == [0, 1, 2, 3, 4]  # at the cap: untouched


def test_the_monitor_keeps_every_other_overview_as_jpeg_and_mosaics_them() -> None:
    """Karma's overview images are kept compressed, as many as the mosaic uses (the soak saw
    24 decoded images, ~1 MB each, fill the launcher during the observation)."""
    from types import SimpleNamespace

    import cv2

    from deploy.monitor import OVERVIEW_KEPT, MissionMonitor
    from uav_sim.scenario import load_scenario

    rng = np.random.default_rng(5)
    scene = cv2.resize(rng.integers(0, 255, (90, 160, 3), dtype=np.uint8), (1280, 720))
    scene = cv2.GaussianBlur(scene, (0, 0), 3)
    monitor = MissionMonitor(load_scenario("lousa"), [])
    monitor._on_overview(SimpleNamespace(value={"jpeg": b""}))  # before the observation
    monitor.observing_since = 0.0
    monitor._on_overview(SimpleNamespace(value={"jpeg": b"not a jpeg"}))
    for k in range(3 * OVERVIEW_KEPT):
        crop = scene[100:420, 8 * k : 8 * k + 480]
        jpeg = cv2.imencode(".jpg", crop, [cv2.IMWRITE_JPEG_QUALITY, 92])[1].tobytes()
        monitor._on_overview(SimpleNamespace(value={"jpeg": jpeg}))
    assert len(monitor.overview) == OVERVIEW_KEPT
    assert all(type(j) is bytes for j in monitor.overview)
    assert monitor.overview_where == [None] * OVERVIEW_KEPT  # no camera in these records
    mosaic, gsd = monitor._mosaic()
    # 12 images 16 px apart: wider than one
    assert mosaic is not None and mosaic.shape[1] > 480 + 8 * OVERVIEW_KEPT and gsd is None


def test_the_monitor_keeps_a_few_ir_frames_spread_over_the_mission() -> None:
    from types import SimpleNamespace

    from deploy.monitor import SAMPLE_FRAMES_KEPT, MissionMonitor
    from uav_sim.scenario import load_scenario

    monitor = MissionMonitor(load_scenario("lousa"), [])
    for k in range(1000):
        monitor._on_sample_frame(SimpleNamespace(value={"t": float(k)}))
    times = [v["t"] for v in monitor.sample_frames]
    assert len(times) <= SAMPLE_FRAMES_KEPT and times[0] == 0.0 and times[-1] == 999.0
