"""Several OS processes on loopback: router, writer, second writer, raw zenoh sender, reader.

Figures (late-joiner delay, kill -9 / SIGSTOP → leave delay) are printed, not asserted: timing
belongs in benchmarks. The asserts are about what is seen.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from blackboard.config import free_port
from blackboard.core import Blackboard

from .helpers import wait_for

NODE = str(Path(__file__).with_name("mp_node.py"))


def _spawn(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


@pytest.fixture
def router():
    port = free_port()
    proc = _spawn("-m", "deploy", "router", "--listen", f"tcp/127.0.0.1:{port}")
    assert "listening" in proc.stdout.readline()
    yield f"tcp/127.0.0.1:{port}"
    proc.terminate()
    proc.wait(10)


def test_processes_late_joiner_second_writer_bad_records_kill(router):
    mission = "mp"
    writer = _spawn(NODE, "writer", router, mission, "wnode", "mp/state")
    try:
        assert writer.stdout.readline().strip() == "ready"
        time.sleep(0.3)  # the writer is well ahead: the reader below is a late joiner
        t_open = time.monotonic()
        with Blackboard.open(mission, "reader", mode="client", connect=(router,)) as bb:
            bb.replicate("mp/**")
            first = wait_for(lambda: bb.read("mp/state"), timeout=10)
            t_late = time.monotonic() - t_open
            assert first is not None and first.writer == "wnode" and first.seq > 1
            print(f"\nlate joiner: current state after {t_late * 1000:.0f} ms (open included)")

            second = _spawn(NODE, "second", router, mission, "snode", "mp/state")
            out, _ = second.communicate(timeout=30)
            assert second.returncode == 3 and "already written by node 'wnode'" in out

            seq_before = bb.read("mp/state").seq
            raw = _spawn(NODE, "raw", router, mission)
            assert raw.communicate(timeout=30)[0].strip() == "sent"
            want = {"garbage", "truncated", "not_finite", "type", "envelope"}
            assert wait_for(lambda: want <= set(bb.stats()["rejected"]))
            st = bb.stats()
            assert st["rejected"]["second_writer"] >= 1
            print(f"rejected: {st['rejected']}")
            # valid traffic kept flowing, the intruder's value never showed
            assert wait_for(lambda: bb.read("mp/state").seq > seq_before + 5)
            assert bb.read("mp/state").writer == "wnode"
            assert bb.read("mp/state").value["n"] < 10**9
            # out-of-order arrivals never move the replica back
            assert wait_for(lambda: bb.read("mp/ooo") and bb.read("mp/ooo").seq == 6)
            assert bb.read("mp/ooo").value == {"seq": 6}
            assert bb.stats()["out_of_order"] >= 3

            left = threading.Event()
            t_left: list[float] = []

            def on_nodes(event: str, node: str) -> None:
                if event == "leave" and node == "wnode":
                    t_left.append(time.monotonic())
                    left.set()

            bb.on_nodes(on_nodes)
            assert "wnode" in bb.nodes()
            t_kill = time.monotonic()
            os.kill(writer.pid, signal.SIGKILL)
            assert left.wait(15)
            print(f"kill -9 → leave event after {(t_left[0] - t_kill) * 1000:.0f} ms")
            assert "wnode" not in bb.nodes()
    finally:
        writer.kill()
        writer.wait(10)


def test_frozen_process_leaves_after_lease(router):
    """SIGSTOP keeps the TCP link open: only the ~2 s lease can tell the node is gone."""
    frozen = _spawn(NODE, "writer", router, "mp2", "frozen", "mp/state")
    try:
        assert frozen.stdout.readline().strip() == "ready"
        with Blackboard.open("mp2", "reader", mode="client", connect=(router,)) as bb:
            assert wait_for(lambda: "frozen" in bb.nodes())
            left = threading.Event()
            bb.on_nodes(lambda ev, n: left.set() if (ev, n) == ("leave", "frozen") else None)
            t0 = time.monotonic()
            os.kill(frozen.pid, signal.SIGSTOP)
            assert left.wait(15)
            print(f"\nSIGSTOP → leave event after {(time.monotonic() - t0) * 1000:.0f} ms")
    finally:
        frozen.kill()
        frozen.wait(10)
