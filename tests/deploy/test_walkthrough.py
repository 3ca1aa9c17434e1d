"""The docs walk-through (docs/mission.md, "Standalone nodes"): router, DACLE, the AIIPs, the
control centre and the simulator, each its own process on loopback, raise the same alarms as
the embedded mission: the distractor's alarm discarded, the fire's confirmed near it."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from blackboard.config import free_port
from deploy.mission import Mission, MissionOptions

SMALL = Path(__file__).parent / "data" / "small.toml"
ROOT = Path(__file__).resolve().parents[2]


def _comets(*args: str, log: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "deploy", *args],
        stdout=log.open("w"),
        stderr=subprocess.STDOUT,
        cwd=ROOT,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )


def _wait_for(path: Path, text: str, proc: subprocess.Popen, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while text not in path.read_text():
        assert proc.poll() is None, f"{path.name}: exited {proc.returncode}: {path.read_text()}"
        assert time.monotonic() < deadline, f"{path.name}: no {text!r}: {path.read_text()}"
        time.sleep(0.3)


def _final_alarms(endpoint: str, mission: str) -> list[dict]:
    res = subprocess.run(
        [sys.executable, "-m", "deploy", "bb", "get", "dacle/alarms/*", "--json",
         "--connect", endpoint, "--mission", mission],
        capture_output=True, text=True, timeout=120, cwd=ROOT,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    return [r["value"] for r in json.loads(res.stdout)]


def _near(a: dict, b: dict) -> bool:
    """Within 15 m, or one alarm within the other's uncertainty (χ²₂ 99.9 %: d² ≤ 13.8).

    A false alarm discarded on the fire sensor's grid alone keeps σ ≈ 8 m; where the two runs'
    timings let the cameras refine it first, it moved by more than 15 m but not by more than
    the two covariances allow.
    """
    d = np.array(a["position"][:2]) - np.array(b["position"][:2])
    if np.hypot(*d) < 15.0:
        return True
    C = np.array(a["cov"])[:2, :2] + np.array(b["cov"])[:2, :2]
    return float(d @ np.linalg.solve(C, d)) <= 13.8


def _match(live: list[dict], embedded: list[dict]) -> None:
    """Each embedded alarm has a walk-through alarm of the same status near it."""
    for want in embedded:
        near = [a for a in live if a["status"] == want["status"] and _near(a, want)]
        assert near, f"no {want['status']} alarm near {want['position']}: {live}"


@pytest.mark.slow
def test_walkthrough_raises_the_same_alarms_as_the_embedded_mission(tmp_path: Path) -> None:
    embedded = Mission(
        MissionOptions(
            scenario=str(SMALL), out=tmp_path / "embedded", max_sim_time=120,
            observe_time=20, report=False, record=False, progress=None,
        )
    ).run()  # fmt: skip
    fire = np.array(embedded["true_fires"][0])
    assert sorted(a["status"] for a in embedded["alarms"]) == ["confirmed", "discarded"]

    endpoint = f"tcp/127.0.0.1:{free_port('127.0.0.1')}"
    common = ["--connect", endpoint, "--mission", "walk"]
    scen = ["--scenario", str(SMALL)]
    procs: list[subprocess.Popen] = []
    try:
        logs = tmp_path / "logs"
        logs.mkdir()
        router = _comets("router", "--listen", endpoint, log=logs / "router.log")
        procs.append(router)
        _wait_for(logs / "router.log", "listening", router)
        dacle = _comets("dacle", *scen, *common, log=logs / "dacle.log")
        procs.append(dacle)
        for cam in ("ir", "visual"):
            procs.append(
                _comets("aiip", "--uav", "heliv", "--cam", cam, *scen, *common,
                        log=logs / f"aiip-{cam}.log")
            )  # fmt: skip
        control = _comets("node", "control", *scen, *common, "--realtime", log=logs / "c.log")
        procs.append(control)
        _wait_for(logs / "dacle.log", "dacle: running", dacle)
        _wait_for(logs / "c.log", "control: running", control)
        for k, cam in enumerate(("ir", "visual")):
            _wait_for(logs / f"aiip-{cam}.log", "watching", procs[2 + k])
        sim = _comets(
            "sim", *scen, *common, "--no-control", "--speed", "2",
            "--cameras", "heliv/ir,heliv/visual", "--duration", "90", log=logs / "sim.log",
        )  # fmt: skip
        procs.append(sim)
        sim.wait(timeout=400)  # 90 simulated s at 2x, plus start-up on a loaded machine
        time.sleep(3.0)  # DACLE's reorder window releases the last records
        live = _final_alarms(endpoint, "walk")
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
    _match(live, embedded["alarms"])
    confirmed = [a for a in live if a["status"] == "confirmed"]
    assert len(confirmed) == 1, live
    assert np.hypot(*(np.array(confirmed[0]["position"][:2]) - fire[:2])) < 3.0, confirmed
