"""``comets launch --hosts netns``: each UAV and the ground station in its own network
namespace (veth + bridge in 10.77.0.0/24); the outcome equals the embedded run's and the
namespaces are gone afterwards. Needs root (CI runs it with --full)."""

from __future__ import annotations

import os
import subprocess
import time

import pytest

from deploy import netns
from tests.deploy.test_launch_e2e import (
    assert_clean_run,
    assert_same_outcome,
    embedded_summary,
    run_launch,
    small_mission,
)

pytestmark = pytest.mark.netns


def _ours() -> str:
    """Namespaces and bridges of this machine's COMETS launches."""
    ns = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    br = subprocess.run(
        ["ip", "-o", "link", "show", "type", "bridge"], capture_output=True, text=True
    )
    lines = [l for l in ns.splitlines() if l.startswith(netns.NS_PREFIX)]
    lines += [l for l in br.stdout.splitlines() if f": {netns.BRIDGE_PREFIX}" in l]
    return "\n".join(lines)


@pytest.fixture
def need_netns():
    # these tests run only with --full, the CI command, and CI runs as root with iproute2:
    # missing namespaces are a failure there, never a skip
    reason = netns.available()
    if reason:
        pytest.fail(f"netns hosts unavailable: {reason}")


def test_namespaces_are_created_and_removed(need_netns):
    hosts = netns.NetnsHosts(["ground", "heliv"], link_rate_mbit=20)
    with hosts:
        for host, shaped in (("heliv", True), ("ground", False)):
            qdisc = subprocess.run(
                [*hosts.wrap(host), "tc", "qdisc", "show", "dev", "eth0"],
                capture_output=True,
                text=True,
            ).stdout
            assert ("tbf" in qdisc and "rate 20Mbit" in qdisc) == shaped, qdisc
        ns = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
        assert hosts.namespace("ground") in ns and hosts.namespace("heliv") in ns
        res = subprocess.run(
            [*hosts.wrap("heliv"), "ip", "-o", "-4", "addr", "show", "dev", "eth0"],
            capture_output=True,
            text=True,
        )
        assert f"{hosts.address('heliv')}/24" in res.stdout
        assert hosts.address("ground") == "10.77.0.2" and hosts.router_address == "10.77.0.1"
    assert hosts.namespace("ground") not in _ours()
    assert hosts.bridge not in _ours()


def test_launch_in_network_namespaces(tmp_path, need_netns):
    embedded = embedded_summary(tmp_path / "embedded")
    mission = f"n{os.getpid()}x{time.time_ns() % 10**9}"
    out = tmp_path / "netns"
    # the vehicles' air links are rate-limited: the lockstep keeps the outcome
    links = ("--link-rate", "20")
    launched = run_launch(small_mission(tmp_path), out, "--hosts", "netns", *links, mission=mission)
    assert_same_outcome(launched, embedded)
    assert launched["hosts"] == "netns"
    assert_clean_run(out, mission)
    # every node ran inside its host's namespace and reached the router on the bridge
    text = (out / "logs" / "sim-heliv.log").read_text()
    assert "ip netns exec comets-" in text and "--connect tcp/10.77.0.1:" in text
    assert "-heliv " in text.splitlines()[0]
    assert "-ground " in (out / "logs" / "dacle.log").read_text().splitlines()[0]
    assert "-marvin " in (out / "logs" / "aiip-marvin-photo.log").read_text().splitlines()[0]
    assert _ours() == ""  # the launcher removed its namespaces and bridge
