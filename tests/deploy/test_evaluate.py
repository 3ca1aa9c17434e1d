"""``comets evaluate``: the randomization's distribution, transient ghosts, causes of misses,
``--jobs`` and ``--json``."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from deploy.evaluate import aggregate, score_run
from deploy.history import AlarmSample, GridSnapshot, MissionHistory
from uav_sim.randomize import randomized_scenario
from uav_sim.scenario import load_scenario

SMALL = Path(__file__).parent / "data" / "small.toml"


def test_randomization_covers_the_documented_distribution() -> None:
    base = load_scenario("lousa")
    rng = np.random.default_rng(5)
    variants = [randomized_scenario(base, rng, latest_start=800.0) for _ in range(200)]
    counts = [len(v.fires) for v in variants]
    assert set(counts) == {0, 1, 2, 3}
    fires = [f for v in variants for f in v.fires]
    radii = np.array([f.radius for f in fires])
    assert radii.min() >= 0.3 and radii.max() <= 1.5 and (radii <= 0.6).any()
    ratio = np.array([f.intensity for f in fires]) / base.fires[0].intensity
    assert ratio.min() >= 0.2 and ratio.max() <= 1.0
    starts = np.array([f.start for f in fires])
    assert starts.max() <= 800.0 and (starts > 400.0).any() and (starts == 0).any()
    near = []
    for v in variants:
        d = np.array([x.position for x in v.distractors])
        near += [float(np.min(np.hypot(*(d - f.position).T))) for f in v.fires]
    assert min(near) >= 5.0 and (np.array(near) < 10.0).any()
    wind = np.array([np.hypot(*v.wind) for v in variants])
    assert wind.max() <= 3.0 and wind.max() > 2.5
    elev = np.degrees([v.sun_elevation for v in variants])
    assert elev.min() >= 10.0 and elev.max() <= 70.0
    area = base.area
    for v in variants:
        for f in v.fires:
            assert area.e_min + 40 <= f.position[0] <= area.e_max - 40


def _alarm(aid, status, pos, cov=None):
    return {
        "id": aid,
        "status": status,
        "position": [*pos, 200.0],
        "std": [1, 1, 1],
        "cov": (np.eye(3) if cov is None else cov).tolist(),
    }


def test_transient_ghost_and_causes_of_misses() -> None:
    fires = [[0.0, 0.0, 200.0], [100.0, 0.0, 200.0], [0.0, 100.0, 200.0], [100.0, 100.0, 200.0]]
    fires.append([162.0, 162.0, 200.0])  # read by the grid, but its cells joined another region
    summary = {
        "seed": 3,
        "true_fires": fires,
        "alarms": [
            _alarm(1, "discarded", (50.0, 50.0)),  # a ghost, confirmed for a while
            _alarm(2, "tentative", (101.0, 0.0)),
            _alarm(3, "discarded", (0.0, 99.0)),
        ],
        "events": [{"t": 30.0, "type": "confirmed", "alarm": 1}],
        "sim_time_s": 500.0,
        "wall_time_s": 5.0,
    }
    h = MissionHistory()
    pos = np.array([50.0, 50.0, 200.0])
    h.add_alarm(1, AlarmSample(20.0, pos, np.eye(3), 0.8, "tentative"))
    h.add_alarm(1, AlarmSample(30.0, pos, np.eye(3), 0.95, "confirmed"))
    h.add_alarm(1, AlarmSample(40.0, pos, np.eye(3), 0.1, "discarded"))
    # the grid changed at (0, 0) at t=100 and never at (100, 100) after t=50
    g0 = np.full((50, 50), 0.5)
    g1 = g0.copy()
    g1[0, 0] = 0.2
    g1[25, 25] = 0.3
    g1[40, 40] = 0.8  # above the grid's alarm threshold from t=50 on
    for k in range(30):
        h.add_grid(GridSnapshot(10.0 * k, g0 if k < 5 else g1, (0.0, 0.0), 4.0))
    info = [
        {"radius": 0.5, "start": 0.0},
        {"radius": 1.0, "start": 0.0},
        {"radius": 1.0, "start": 0.0},
        {"radius": 1.0, "start": 400.0},
        {"radius": 1.0, "start": 20.0},
    ]
    o = score_run(summary, fire_info=info, history=h)
    assert o.detected == 0 and o.false_confirmations == 0
    assert o.transient_false_confirmations == 1  # final state alone would not show it
    assert o.misses == {
        "still_tentative": 1,
        "discarded_by_cameras": 1,
        "in_another_region": 1,
        "started_after_last_look": 1,
        "never_sensed": 1,
    }
    assert o.small_fires == 1 and o.small_detected == 0
    m = aggregate([o])
    assert m["transient_false_confirmations"] == 1 and m["misses"]["never_sensed"] == 1
    assert m["small_fire_detection_rate"] == 0.0


def test_time_to_confirm_counts_from_the_fire_start() -> None:
    summary = {
        "seed": 1,
        "true_fires": [[0.0, 0.0, 200.0]],
        "alarms": [_alarm(1, "confirmed", (0.5, 0.0))],
        "events": [{"t": 900.0, "type": "confirmed", "alarm": 1}],
        "sim_time_s": 1000.0,
        "wall_time_s": 1.0,
    }
    o = score_run(summary, fire_info=[{"radius": 0.4, "start": 700.0}])
    assert o.confirm_times_s == [pytest.approx(200.0)] and o.small_detected == 1


@pytest.mark.slow
def test_evaluate_json_with_two_jobs(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    from deploy.cli import main

    args = ["evaluate", "--scenario", str(SMALL), "--runs", "2", "--jobs", "2", "--json"]
    args += ["--patrol", "200", "--revisit", "130", "--max-time", "400", "--observe", "5"]
    assert main([*args, "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    metrics = json.loads(out)  # stdout is one JSON document
    assert metrics["runs"] == 2 and len(metrics["per_run"]) == 2
    assert set(metrics["misses"]) == {
        "still_tentative",
        "discarded_by_cameras",
        "in_another_region",
        "started_after_last_look",
        "never_sensed",
    }
    assert json.loads((tmp_path / "metrics.json").read_text())["runs"] == 2
    assert all(math.isfinite(r["sim_time_s"]) for r in metrics["per_run"])


@pytest.mark.slow
def test_sigterm_stops_the_evaluation_and_its_workers(tmp_path: Path) -> None:
    import signal
    import subprocess
    import sys
    import time

    cmd = [sys.executable, "-m", "deploy", "evaluate", "--scenario", str(SMALL), "--runs", "6"]
    cmd += ["--jobs", "2", "--patrol", "200", "--revisit", "130", "--max-time", "400"]
    cmd += ["--out", str(tmp_path)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def workers() -> list[int]:
        out = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True)
        return [int(p) for p in out.stdout.split()]

    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(workers()) < 2:
        time.sleep(0.5)
    started = workers()
    assert len(started) >= 2, "no workers"
    time.sleep(3.0)  # inside their missions
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=120)
    assert proc.returncode == 130
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and any(Path(f"/proc/{p}").exists() for p in started):
        time.sleep(0.5)
    assert not [p for p in started if Path(f"/proc/{p}").exists()], "workers left running"
