"""``comets soak`` for 2 minutes on the small mission (slow): every process sampled throughout,
none died, and the growth report is written (the 30-minute command is documented in
docs/deploy.md, "Soak")."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tests.deploy.test_launch_e2e import NODES, small_mission


@pytest.mark.slow
def test_two_minute_soak(tmp_path):
    out = tmp_path / "soak"
    cmd = [sys.executable, "-m", "deploy", "soak", str(small_mission(tmp_path)), "--json"]
    cmd += ["--minutes", "2", "--every", "5", "--speed", "4", "--warmup", "40", "--out", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    result = json.loads(res.stdout)
    assert result == json.loads((out / "soak.json").read_text())
    assert not result["ended_early"]
    assert result["samples"] >= 15
    procs = result["processes"]
    assert set(procs) == NODES | {"router", "launcher"}, sorted(procs)
    for name, g in procs.items():
        assert g["rss_after_warmup_mib"] > 50, (name, g)  # sampled once running, not at start
        if name != "launcher":  # its monitor keeps frames for the report by design
            # a leak of a few MB per minute shows; measured here: router 0.0 %, nodes 0-10 %
            assert g["growth_pct"] < 30.0, (name, g)
    boards = result["boards_last"]
    assert {"dacle", "control", "heliv", "sim-heliv"} <= set(boards)
    for b in boards.values():
        assert b["slots"] >= 0 and b["watch_overflow"] >= 0
    lines = (out / "soak.jsonl").read_text().splitlines()
    assert len(lines) == result["samples"]
    assert json.loads((out / "run" / "summary.json").read_text())["end"] == "interrupted"
