"""The DACLE node on a real blackboard: in-process, and a ``kill -9`` of ``comets dacle``."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import dacle
from comets_core.messages import Alarm, Event, FireMeasure, Measures
from dacle.core import DacleConfig

blackboard = pytest.importorskip("blackboard")
REPO = Path(dacle.__file__).resolve().parents[1]


def _frame(k: int, x=(10.0, 10.0, 0.0)) -> dict:
    pos = np.asarray(x, float) + [0.1 * k, 0.0, 0.0]
    fm = FireMeasure(pos, np.eye(3) * 4.0, np.zeros(2), 5.0)
    return Measures(float(k), "heliv", "ir", k, 1.0, 0.089, (fm,)).to_dict()


def _wait_alarm(bb, n: int, timeout: float = 20.0) -> Alarm | None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        recs = bb.query("dacle/alarms/*", timeout=1.0)
        if recs:
            a = Alarm.from_dict(recs[0].value)
            if a.n_measures >= n:
                return a
        time.sleep(0.1)
    return None


def test_node_in_process_fuses_publishes_and_rejects(tmp_path) -> None:
    from blackboard import Channel, Mesh
    from dacle.node import DacleNode

    with Mesh("dacletest") as mesh:
        src, obs = mesh.node("aiip-heliv-ir"), mesh.node("obs")
        events = []
        obs.watch("dacle/events", lambda rec: events.append(Event.from_dict(rec.value)))
        node = DacleNode(
            mesh.node("dacle"),
            DacleConfig(reorder_window=0.0, known_uavs=("heliv",)),
            state_dir=tmp_path / "s",
        ).start()
        try:
            # (the blackboard's codec already refuses NaN / non-PSD values at the writer;
            # DACLE's own checks catch what the codec cannot know, e.g. an unknown vehicle)
            bad = _frame(99) | {"uav": "ghost"}
            src.write("aiip/ghost/ir/measures", bad, channel=Channel.CONTROL)
            for k in range(4):
                src.write("aiip/heliv/ir/measures", _frame(k), channel=Channel.CONTROL)
                time.sleep(0.05)
            a = _wait_alarm(obs, 4)
            assert a is not None and a.n_measures == 4 and a.status == "tentative"
            end = time.monotonic() + 5
            while not events and time.monotonic() < end:
                time.sleep(0.05)
            assert [e.type for e in events] == ["detected"]
            st = node.stats()
            assert st["counts"]["rejected:unknown_uav"] == 1 and st["node_errors"] == 0
        finally:
            node.stop()


def test_kill_dash_nine_of_the_dacle_command(tmp_path) -> None:
    from blackboard import Channel, Mesh

    with Mesh("daclekill") as mesh:
        src, obs = mesh.node("aiip-heliv-ir"), mesh.node("obs")
        args = [
            sys.executable, "-m", "deploy.cli", "dacle", "--mission", "daclekill",
            "--connect", mesh.endpoint, "--state-dir", str(tmp_path / "state"), "--no-fsync",
        ]  # fmt: skip
        env = dict(os.environ, PYTHONPATH=str(REPO))

        def launch() -> subprocess.Popen:
            p = subprocess.Popen(args, stdout=subprocess.PIPE, text=True, env=env)
            assert "running" in p.stdout.readline()
            return p

        child = launch()
        try:
            for k in range(5):
                src.write("aiip/heliv/ir/measures", _frame(k), channel=Channel.CONTROL)
                time.sleep(0.05)
            a = _wait_alarm(obs, 5)
            assert a is not None and a.n_measures == 5
            os.kill(child.pid, signal.SIGKILL)
            child.wait(timeout=10)
            child = launch()  # the blackboard re-delivers the last measure: a duplicate
            time.sleep(1.5)
            for k in range(5, 8):
                src.write("aiip/heliv/ir/measures", _frame(k), channel=Channel.CONTROL)
                time.sleep(0.05)
            a = _wait_alarm(obs, 8)
            assert a is not None and a.n_measures == 8  # none lost, none counted twice
            time.sleep(1.5)
            assert Alarm.from_dict(obs.query("dacle/alarms/*")[0].value).n_measures == 8
            child.send_signal(signal.SIGTERM)
            stats = json.loads(child.stdout.read().strip().splitlines()[-1])
            assert stats["counts"].get("duplicate", 0) >= 1  # the re-delivery was recognised
            assert stats["counts"]["accepted:measures"] == 8
        finally:
            child.send_signal(signal.SIGTERM)
            try:
                child.wait(timeout=10)
            except subprocess.TimeoutExpired:
                child.kill()
