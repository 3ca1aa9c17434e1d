"""A node's ledger counts the bytes of each key it wrote; link_usage sets them against a link."""

from __future__ import annotations

from blackboard import Channel
from blackboard.mesh import Mesh
from deploy.link_usage import link_usage
from deploy.plan import NodeSpec


def test_ledger_bytes_per_key_and_link_usage() -> None:
    with Mesh("ledgerbytes") as mesh:
        bb = mesh.node("heliv")
        for i in range(5):
            bb.write("uav/heliv/pose", {"t": float(i), "v": [1.0] * 10}, Channel.TELEMETRY)
        bb.write("uav/heliv/cam/ir/frame", b"x" * 6000, Channel.BULK)  # a blob record
        ledger = bb.ledger()
    sizes = ledger["bytes"]
    assert ledger["written"]["uav/heliv/pose"] == ["telemetry", 5]
    assert 5 * 100 < sizes["uav/heliv/pose"] < 5 * 200  # ~120 B each: envelope + value
    assert 6000 < sizes["uav/heliv/cam/ir/frame"] < 6100  # the bytes + the attachment
    links = {"heliv": {"up": {"bytes": 10_000}, "down": {"bytes": 100}}}
    specs = [NodeSpec("sim-heliv", "heliv"), NodeSpec("dacle", "ground")]
    u = link_usage({"heliv": {"ledger": ledger}}, specs, links)["heliv"]
    assert u["records_bytes"] == sum(sizes.values())
    assert u["overhead_bytes"] == 10_000 - u["records_bytes"]
    assert list(u["by_key"])[0] == "uav/heliv/cam/ir/frame"  # the largest first
    kept = link_usage({"heliv": {"ledger": ledger}}, specs, links, {"uav/heliv/cam/ir/frame"})
    k = kept["heliv"]
    assert list(k["by_key"]) == ["uav/heliv/pose"] and k["on_board"]["uav/heliv/cam/ir/frame"]
    assert k["records_bytes"] == sizes["uav/heliv/pose"]
