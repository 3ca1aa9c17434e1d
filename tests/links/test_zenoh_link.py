"""Zenoh sessions through the link emulator: records cross it, and an outage shorter than the
lease loses no control record (they queue, reliable and BLOCK, and arrive after it)."""

from __future__ import annotations

import subprocess
import sys
import time

import zenoh

from blackboard import Blackboard, Channel
from blackboard.config import build_config
from deploy.linkproxy import LinkParams, LinkProxy, parse_endpoint
from tests.links.conftest import wait_for


def _router() -> tuple[zenoh.Session, str]:
    conf, listen = build_config("router")
    return zenoh.open(conf), listen[0]


def test_control_records_cross_a_slow_link_and_survive_a_short_outage() -> None:
    router, endpoint = _router()
    proxy = LinkProxy(parse_endpoint(endpoint), LinkParams(rate_bps=200_000, delay_s=0.05))
    proxy.start()
    got: list[int] = []
    try:
        reader = Blackboard.open("linktest", "ground", mode="client", connect=endpoint)
        writer = Blackboard.open("linktest", "uav", mode="client", connect=proxy.endpoint)
        w = reader.watch("uav/x/alarm", lambda rec: got.append(rec.value["i"]))
        assert wait_for(lambda: "uav" in reader.nodes(), 10.0)
        for i in range(20):
            writer.write("uav/x/alarm", {"i": i}, Channel.CONTROL)
        assert wait_for(lambda: len(got) == 20, 10.0)
        proxy.down("hold")  # shorter than the 2 s lease: the session survives
        for i in range(20, 40):
            writer.write("uav/x/alarm", {"i": i}, Channel.CONTROL)
        time.sleep(1.0)
        during = len(got)
        proxy.up()
        assert wait_for(lambda: len(got) == 40, 10.0)
        assert during == 20  # nothing crossed while the link was down
        assert got == list(range(40))  # none lost, none reordered
        assert "uav" in reader.nodes()  # never seen leaving
        assert proxy.stats()["up"]["bytes"] > 0 and proxy.stats()["connections"] >= 1
        w.close()
        writer.close()
        reader.close()
    finally:
        proxy.close()
        router.close()


def test_linkproxy_command_bad_input_is_one_line_exit_2() -> None:
    for argv in (
        ["--to", "tcp/127.0.0.1:7447", "--rate", "-5"],
        ["--to", "tcp/127.0.0.1:7447", "--outage", "9-3"],
        ["--to", "nonsense"],
    ):
        r = subprocess.run(
            [sys.executable, "-m", "deploy", "linkproxy", *argv, "--duration", "0.1"],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert r.returncode == 2, (argv, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1 and "comets linkproxy:" in r.stderr


def test_linkproxy_command_runs_and_takes_commands() -> None:
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "deploy",
            "linkproxy",
            "--to",
            "tcp/127.0.0.1:9",
            "--rate",
            "64k",
            "--speed",
            "4",
            "--duration",
            "1.0",
            "--json",
        ],
        input="set delay_s=0.5\ndown reset\nstats\n",
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    import json

    stats = json.loads(r.stdout)
    assert stats["params"]["rate_bps"] == 256_000  # 64 kbit/s at 4x
    assert stats["params"]["delay_s"] == 0.5  # the live change
    assert stats["outages"] == 1
