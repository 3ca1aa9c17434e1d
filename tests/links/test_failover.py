"""Redundant links: a UAV session with two links (Wi-Fi and a radio modem,
each its own proxy, both in its connect endpoints) keeps working when either one dies."""

from __future__ import annotations

import time

import pytest
import zenoh

from blackboard import Blackboard, Channel
from blackboard.config import build_config
from deploy.linkproxy import LinkParams, LinkProxy, parse_endpoint
from tests.links.conftest import wait_for


@pytest.mark.parametrize("mode", ["reset", "hold"])
def test_uav_with_two_links_survives_either_dying(mode: str) -> None:
    conf, listen = build_config("router")
    router = zenoh.open(conf)
    up = parse_endpoint(listen[0])
    wifi = LinkProxy(up, LinkParams(rate_bps=6e6, delay_s=0.005), name="wifi").start()
    modem = LinkProxy(up, LinkParams(rate_bps=64e3, delay_s=0.1), name="modem").start()
    got: list[int] = []
    try:
        ground = Blackboard.open("failover", "ground", mode="client", connect=listen[0])
        uav = Blackboard.open(
            "failover", "uav", mode="client", connect=[wifi.endpoint, modem.endpoint]
        )
        ground.watch("uav/x/alarm", lambda r: got.append(r.value["i"]))
        assert wait_for(lambda: "uav" in ground.nodes(), 10.0)
        links = {p.name: p for p in (wifi, modem)}
        active = next(p for p in links.values() if p.stats()["open_connections"])
        other = next(p for p in links.values() if p is not active)
        for i in range(40):
            uav.write("uav/x/alarm", {"i": i}, Channel.CONTROL)
            time.sleep(0.05)
            if i == 10:
                active.down(mode)  # the link in use dies
        assert wait_for(lambda: len(got) == 40, 20.0), got
        assert got == list(range(40))  # nothing lost, nothing reordered
        assert other.stats()["open_connections"] >= 1  # the other link carries it now
        assert other.stats()["up"]["bytes"] > 0
        uav.close()
        ground.close()
    finally:
        wifi.close()
        modem.close()
        router.close()
