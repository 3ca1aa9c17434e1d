"""Free-running mode: the world keeps the wall clock, nobody waits."""

from __future__ import annotations

from pathlib import Path

import pytest

from comets_core.lockstep import ProgressReporter
from deploy.mission import Mission, MissionOptions

SMALL = Path(__file__).parents[1] / "deploy" / "data" / "small.toml"


class _Board:
    def __init__(self) -> None:
        self.writes: list[tuple[str, dict]] = []

    def write(self, key: str, value: dict, channel: object = None) -> int:
        self.writes.append((key, value))
        return len(self.writes) - 1


def test_progress_reporter_publishes_only_when_time_moves_on() -> None:
    bb = _Board()
    rep = ProgressReporter(bb, "dacle")
    assert rep.wait(5, timeout=0.0)  # never waits
    rep.report(float("-inf"))
    rep.report(3.0)
    rep.report(3.0)
    rep.report(2.0)
    rep.report(4.5)
    assert [v["t"] for _, v in bb.writes] == [3.0, 4.5]
    assert [v["step"] for _, v in bb.writes] == [0, 1]
    assert {k for k, _ in bb.writes} == {"progress/dacle"}


def test_small_mission_free_running_at_high_speed(tmp_path: Path) -> None:
    opts = MissionOptions(
        scenario=str(SMALL),
        out=tmp_path,
        realtime=True,
        speed=8.0,
        max_sim_time=400,
        observe_time=20,
        record=False,
        report=False,
        progress=None,
    )
    summary = Mission(opts).run()
    assert summary["end"] in ("observation done", "patrol done", "time limit")
    # the fleet found the fire: an alarm near it (whether it is confirmed in free-running
    # depends on which frames the AIIPs got, as on a real link)
    assert min(a["error_m"] for a in summary["alarms"]) < 2.0, summary["alarms"]
    assert summary["sim_time_s"] >= 20
    # frames nobody read were replaced by fresher ones: fewer received than sent
    assert summary["messages"]["bulk"]["sent"] >= summary["messages"]["bulk"]["received"] > 0
    # free-running loses no control record: every consumer got all it watches
    control = summary["messages"]["control"]
    assert control["expected"] > 0 and control["lost"] == 0, control
    assert {"dacle", "control", "aiip-heliv-ir"} <= set(control["consumers"])


def test_realtime_speed_must_be_positive(capsys: pytest.CaptureFixture[str]) -> None:
    from deploy.cli import main

    assert main(["mission", "--realtime", "--speed", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--speed" in err[0]
