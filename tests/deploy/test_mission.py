"""``comets mission`` end to end on a small scenario: outcome, outputs, replay, determinism."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from deploy.evaluate import aggregate, score_run
from deploy.mission import Mission, MissionOptions
from deploy.nodes import dacle_config
from deploy.replay import replay
from uav_sim.world import World

SMALL = Path(__file__).parent / "data" / "small.toml"


def _run(out: Path, report: bool = True) -> dict:
    opts = MissionOptions(
        scenario=str(SMALL),
        out=out,
        max_sim_time=400,
        observe_time=20,
        report=report,
        progress=None,
    )
    return Mission(opts).run()


@pytest.fixture(scope="module")
def small_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("mission")
    return out, _run(out)


def test_fire_confirmed_and_located(small_run: tuple[Path, dict]) -> None:
    _, summary = small_run
    fire = np.array(summary["true_fires"][0])
    confirmed = [a for a in summary["alarms"] if a["status"] == "confirmed"]
    assert len(confirmed) == 1, summary["alarms"]
    alarm = confirmed[0]
    assert alarm["p"] > 0.9
    assert (
        alarm["error_m"]
        == pytest.approx(  # positions and errors are rounded to mm
            np.hypot(*(np.array(alarm["position"][:2]) - fire[:2])), abs=2e-3
        )
    )
    assert alarm["error_m"] < 2.0
    assert summary["end"] == "observation done"
    assert any(e["type"] == "confirmed" and e["alarm"] == alarm["id"] for e in summary["events"])


def test_summary_layout(small_run: tuple[Path, dict]) -> None:
    out, summary = small_run
    on_disk = json.loads((out / "summary.json").read_text())
    for key in (
        "scenario",
        "seed",
        "true_fires",
        "alarms",
        "events",
        "sim_time_s",
        "wall_time_s",
        "messages",
    ):
        assert key in on_disk, key
    for alarm in on_disk["alarms"]:
        assert set(alarm) >= {"id", "status", "p", "position", "std", "error_m", "sources"}
        assert alarm["status"] in ("confirmed", "discarded", "tentative", "merged")
        assert len(alarm["position"]) == 3 and len(alarm["std"]) == 3
    for ch in ("control", "telemetry", "bulk"):
        m = on_disk["messages"][ch]
        assert m["sent"] > 0 and m["received"] > 0 and m["bytes"] > 0
    assert on_disk["sim_time_s"] > 20 and on_disk["wall_time_s"] > 0


def test_outputs_written(small_run: tuple[Path, dict]) -> None:
    out, _ = small_run
    for name in ("report.html", "alarm_map.png", "timeline.png", "alarms.geojson"):
        assert (out / name).stat().st_size > 0, name
    fc = json.loads((out / "alarms.geojson").read_text())
    assert fc["type"] == "FeatureCollection" and fc["features"]
    lon, lat = fc["features"][0]["geometry"]["coordinates"]  # no ellipsoidal height
    assert -9.0 < lon < -8.0 and 40.0 < lat < 40.3  # Lousã, zone 29 N
    with open(out / "recording.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    topics = {c.topic for c in summary.channels.values()}
    assert "uav/marvin/firesensor" in topics and "dacle/events" in topics


def test_replay_gives_the_same_alarms(small_run: tuple[Path, dict]) -> None:
    out, _ = small_run
    world = World(str(SMALL), cameras=False)
    result = replay(out / "recording.mcap", dacle_config(world.scenario), world.dem)
    assert result.consumed > 50 and result.rejected == 0
    assert result.same_statuses()
    assert result.max_position_difference() < 1e-6


def test_scoring() -> None:
    summary = {
        "seed": 1,
        "true_fires": [[0.0, 0.0, 200.0]],
        "alarms": [
            {
                "id": 1,
                "status": "confirmed",
                "position": [1.0, 0.0, 200.0],
                "std": [1, 1, 1],
                "cov": np.eye(3).tolist(),
            },
            {
                "id": 2,
                "status": "confirmed",
                "position": [80.0, 0.0, 200.0],
                "std": [1, 1, 1],
                "cov": np.eye(3).tolist(),
            },
            {
                "id": 3,
                "status": "discarded",
                "position": [0.0, 0.5, 200.0],
                "std": [1, 1, 1],
                "cov": np.eye(3).tolist(),
            },
        ],
        "events": [{"t": 42.0, "type": "confirmed", "alarm": 1}],
        "sim_time_s": 100.0,
        "wall_time_s": 5.0,
    }
    o = score_run(summary)
    assert (o.detected, o.false_confirmations, o.errors_m, o.consistent) == (1, 1, [1.0], [True])
    m = aggregate([o])
    assert m["detection_rate"] == 1.0 and m["false_confirmations"] == 1
    assert m["median_time_to_confirm_s"] == 42.0 and m["nees_consistency"] == 1.0


@pytest.mark.slow
def test_lockstep_loses_no_record_on_any_class(small_run: tuple[Path, dict]) -> None:
    """A lost frame or pose would change a seeded run (its nodes are lossless and claim their
    slots at start: blackboard.Blackboard.claim); a machine's load must not."""
    _, summary = small_run
    for ch in ("control", "telemetry", "bulk"):
        m = summary["messages"][ch]
        assert m["expected"] > 0 and m["lost"] == 0, (ch, m)
        # per consumer: every record on a slot it watches, each once (the channel's own
        # "received" also counts the launcher's stats/ and launch/ bookkeeping and start-up
        # queries, so it is no measure of loss)
        for node, c in m["consumers"].items():
            assert c["received"] == c["expected"], (ch, node, c)


def test_same_seed_same_summary(small_run: tuple[Path, dict], tmp_path: Path) -> None:
    _, first = small_run
    second = _run(tmp_path, report=False)
    # lockstep makes a seeded run reproduce to the bit, whatever the threads' timing
    assert [a["status"] for a in first["alarms"]] == [a["status"] for a in second["alarms"]]
    for a, b in zip(first["alarms"], second["alarms"], strict=True):
        assert a["position"] == b["position"] and a["p"] == b["p"]


@pytest.mark.slow
def test_lousa_mission_tells_the_papers_story(tmp_path: Path) -> None:
    """The default mission: three grid alarms, the fire confirmed within 1 m, both false
    alarms discarded (paper §5, Table II; the issue's acceptance)."""
    opts = MissionOptions(out=tmp_path, report=False, record=False, progress=None)
    summary = Mission(opts).run()
    confirmed = [a for a in summary["alarms"] if a["status"] == "confirmed"]
    assert len(confirmed) == 1 and confirmed[0]["p"] > 0.9
    assert confirmed[0]["error_m"] <= 1.0
    false = [a for a in summary["alarms"] if a["error_m"] > 10.0]
    assert len(false) >= 2 and all(a["status"] == "discarded" and a["p"] < 0.2 for a in false)


def test_replay_command(small_run: tuple[Path, dict], capsys: pytest.CaptureFixture[str]) -> None:
    from deploy.cli import main

    out, _ = small_run
    assert main(["replay", str(out / "recording.mcap")]) == 0
    assert "same alarms as the live run" in capsys.readouterr().out
    assert main(["replay", str(out / "nope.mcap")]) == 2


def test_evaluate_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from deploy.cli import main

    args = ["evaluate", "--runs", "1", "--scenario", str(SMALL), "--out", str(tmp_path)]
    assert main([*args, "--max-time", "300", "--observe", "10", "--patrol", "0"]) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    for key in (
        "runs",
        "detection_rate",
        "small_fire_detection_rate",
        "false_confirmations",
        "transient_false_confirmations",
        "misses",
        "median_error_m",
        "p95_error_m",
        "nees_consistency",
        "median_time_to_confirm_s",
    ):
        assert key in metrics, key
    run = metrics["per_run"][0]
    assert metrics["runs"] == 1 and run["detected"] + sum(run["misses"].values()) == run["fires"]
    assert metrics["runs_requested"] == 1 and metrics["completed_runs"] == [0]
    assert main(["evaluate", "--runs", "0"]) == 2
    assert main(["evaluate", "--jobs", "0"]) == 2


def test_no_report_prints_no_report_path(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from deploy.cli import main

    out = tmp_path / "run"
    args = ["mission", "--scenario", str(SMALL), "--out", str(out), "--max-time", "15"]
    assert main([*args, "--observe", "5", "--no-report", "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "outputs in" in printed and "report.html" not in printed
    assert not (out / "report.html").exists() and (out / "summary.json").exists()
