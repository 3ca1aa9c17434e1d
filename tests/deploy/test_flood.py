"""Floods during ``comets launch`` (router side): a 10 s flood at the highest
rate one raw client reaches, on a key nobody consumes and on a key DACLE consumes, neither
aborts the launch nor changes the outcome (the router's per-source limits and the monitor's
recorded key families, deploy/ratelimit.py). The extra wall time is printed (not asserted)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from blackboard.config import free_port
from tests.deploy import attacks
from tests.deploy.test_launch_e2e import SEED, embedded_summary, small_mission
from tests.deploy.test_supervision import assert_fault_free


def launch_flooded(tmp_path: Path, key: str | None) -> tuple[dict, dict | None, float]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    mission = f"f{os.getpid()}x{time.time_ns() % 10**9}"
    out = tmp_path / f"run-{(key or 'none').replace('/', '_')}"
    cmd = [sys.executable, "-m", "deploy", "launch", str(small_mission(tmp_path)), "--quiet"]
    cmd += ["--out", str(out), "--no-report", "--mission", mission, "--seed", str(SEED)]
    cmd += ["--listen", endpoint]
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    report: dict = {}
    flooder = None
    if key is not None:

        def go() -> None:
            log = out / "logs" / "dacle.log"
            deadline = time.monotonic() + 180
            while time.monotonic() < deadline and not (
                log.exists() and "running" in log.read_text()
            ):
                time.sleep(0.2)
            time.sleep(3.0)
            report.update(attacks.flood(endpoint, f"comets/{mission}/{key}", seconds=10.0))

        flooder = threading.Thread(target=go)
        flooder.start()
    try:
        output, _ = proc.communicate(timeout=600)
    finally:
        if flooder is not None:
            flooder.join(timeout=60)
        if proc.poll() is None:
            proc.kill()
    wall = time.monotonic() - t0
    assert proc.returncode == 0, output[-3000:]
    return json.loads((out / "summary.json").read_text()), report or None, wall


@pytest.mark.slow
@pytest.mark.parametrize("key", ["junk/flood", "uav/marvin/firesensor"])
def test_a_flood_neither_aborts_the_launch_nor_changes_the_outcome(tmp_path, key):
    """One flooded launch per key (a nobody-consumes key, a DACLE key) against the embedded
    mission; the fault-free launch is test_supervision's and test_launch_e2e's."""
    embedded = embedded_summary(tmp_path / "embedded")
    summary, report, wall = launch_flooded(tmp_path, key)
    assert report["puts"] > 10_000, report
    assert_fault_free(summary, embedded)
    print(f"flood on {key}: {report}; wall {wall:.1f} s")
