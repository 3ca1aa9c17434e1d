"""Delivery accounting (summary.json ``messages``: expected / received / lost per consumer)."""

from __future__ import annotations

import time

from blackboard import Channel, Mesh
from deploy.delivery import delivery, final_counters, key_matches


def test_key_matches() -> None:
    assert key_matches("uav/*/pose", "uav/heliv/pose")
    assert not key_matches("uav/*/pose", "uav/heliv/cam/ir/frame")
    assert key_matches("**", "uav/heliv/cam/ir/frame")
    assert key_matches("aiip/**", "aiip/heliv/ir/view")
    assert not key_matches("aiip/*/*/measures", "aiip/heliv/ir/view")


def test_expected_received_lost_per_consumer() -> None:
    with Mesh(f"ledger{time.time_ns() % 10**9}") as mesh:
        w = mesh.node("writer")
        r = mesh.node("reader")
        mesh.node("late")
        got: list[int] = []
        r.watch("x/*", lambda rec: got.append(rec.value["i"]))
        time.sleep(0.5)
        for i in range(30):
            w.write("x/alarm", {"i": i}, Channel.CONTROL)
        deadline = time.monotonic() + 5
        while len(got) < 30 and time.monotonic() < deadline:
            time.sleep(0.02)
        stats = {name: final_counters(bb) for name, bb in mesh.nodes.items()}
    # a node that watched nothing of it expects nothing; the reader got everything
    acct = delivery(stats)["control"]
    assert acct["consumers"]["reader"] == {"expected": 30, "received": 30, "lost": 0}
    assert "late" not in acct["consumers"] and "writer" not in acct["consumers"]
    # a consumer that missed records shows them as lost
    stats["reader"]["ledger"]["watches"]["x/*"]["x/alarm"][1] = 25
    acct = delivery(stats)["control"]
    assert acct["consumers"]["reader"]["lost"] == 5 and acct["lost"] == 5
