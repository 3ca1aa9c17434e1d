"""``comets launch --secure`` of the small mission while an authenticated UAV and clients
without credentials attack it: the outcome is the embedded mission's."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh

from blackboard.config import free_port
from tests.deploy import attacks
from tests.deploy.test_launch_e2e import (
    SEED,
    assert_clean_run,
    assert_same_outcome,
    embedded_summary,
    small_mission,
)


def attack_while_running(folder: Path, endpoint: str, mission: str, stop: threading.Event):
    """Until ``stop``: as ``sim-marvin`` (stolen credentials of a real UAV), forge alarms,
    tasks, stops, deletes and tokens every 0.3 s; without credentials, try to connect."""
    report = {"rounds": 0, "refused": 0, "accepted_bad": 0}
    uav = None
    deadline = time.monotonic() + 120
    while not stop.is_set() and time.monotonic() < deadline:
        for conf in (
            attacks.config(folder, "dacle", endpoint, certificate=False),
            attacks.config(folder, "dacle", endpoint, password="guess"),
            attacks.config(folder, "dacle", endpoint.replace("tls/", "tcp/")),
        ):
            got = attacks.try_open(conf)
            if isinstance(got, zenoh.Session):
                report["accepted_bad"] += 1
                got.close()
            else:
                report["refused"] += 1
        if uav is None:
            got = attacks.try_open(attacks.config(folder, "sim-marvin", endpoint))
            uav = got if isinstance(got, zenoh.Session) else None
        if uav is not None:
            attacks.uav_attacks(uav, mission, alarm_ids=list(range(1, 16)))
            report["rounds"] += 1
        stop.wait(0.3)
    if uav is not None:
        uav.close()
    return report


@pytest.mark.slow
def test_secure_launch_survives_attacks(tmp_path):
    path = small_mission(tmp_path)
    folder = tmp_path / "certs"
    res = subprocess.run(
        [sys.executable, "-m", "deploy", "certs", str(folder), "--mission-file", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 0, res.stderr
    embedded = embedded_summary(tmp_path / "embedded")
    endpoint = f"tls/127.0.0.1:{free_port()}"
    mission = f"s{os.getpid()}x{time.time_ns() % 10**9}"
    out = tmp_path / "launch"
    cmd = [sys.executable, "-m", "deploy", "launch", str(path), "--seed", str(SEED)]
    cmd += ["--out", str(out), "--no-report", "--quiet", "--mission", mission]
    cmd += ["--secure", "--certs", str(folder), "--listen", endpoint]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    stop = threading.Event()
    result: dict = {}
    t = threading.Thread(
        target=lambda: result.update(attack_while_running(folder, endpoint, mission, stop))
    )
    t.start()
    try:
        output, _ = proc.communicate(timeout=400)
    finally:
        stop.set()
        t.join(timeout=30)
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, output
    assert result["rounds"] > 0 and result["refused"] > 0, result
    assert result["accepted_bad"] == 0, result
    launched = json.loads((out / "summary.json").read_text())
    assert_same_outcome(launched, embedded)
    assert 99 not in [a["id"] for a in launched["alarms"]]
    assert_clean_run(out, mission)
