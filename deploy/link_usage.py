"""What each UAV's link carried, by key, against what its link proxy counted.

Every node's final counters (``stats/<node>``) hold its blackboard ledger: per key the records it
wrote and the bytes it handed to Zenoh (sample payload and attachment). The nodes of one host
(:mod:`deploy.plan`) share that host's air-ground link, so their ledgers summed by key say what
the records of the UAV put on the uplink; the link proxy's byte counter
(:mod:`deploy.link_params`) says what crossed it. The difference is Zenoh's own traffic: message
headers and key expressions, declarations and liveliness tokens, keep-alives, history and
recovery replies (records sent again to a reader that missed them), and records sent to the
router although no one there reads them.

Examples
--------
>>> from deploy.plan import NodeSpec
>>> stats = {"heliv": {"ledger": {"written": {"uav/heliv/pose": ["telemetry", 10]},
...                               "bytes": {"uav/heliv/pose": 3000}}}}
>>> links = {"heliv": {"up": {"bytes": 4000}, "down": {"bytes": 500}}}
>>> u = link_usage(stats, [NodeSpec("sim-heliv", "heliv")], links)["heliv"]
>>> u["records_bytes"], u["overhead_bytes"], u["by_key"]["uav/heliv/pose"]
(3000, 1000, {'records': 10, 'bytes': 3000})
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from deploy.plan import GROUND, NodeSpec


def link_usage(
    stats: dict[str, dict[str, Any]], specs: Sequence[NodeSpec], links: dict[str, Any]
) -> dict[str, dict[str, Any]]:
    """``{uav: {up_bytes, down_bytes, records_bytes, overhead_bytes, by_key}}`` for each host
    with a link (``by_key``: ``{key: {records, bytes}}``, the largest first)."""
    out: dict[str, dict[str, Any]] = {}
    for host, link in sorted(links.items()):
        if host == GROUND or not isinstance(link, dict):
            continue
        boards = {b for s in specs if s.host == host for b in s.boards}
        per: dict[str, list[int]] = {}
        for board in boards:
            ledger = (stats.get(board) or {}).get("ledger") or {}
            sizes = ledger.get("bytes") or {}
            for key, (_ch, n) in (ledger.get("written") or {}).items():
                acc = per.setdefault(key, [0, 0])
                acc[0] += int(n)
                acc[1] += int(sizes.get(key, 0))
        up = int((link.get("up") or {}).get("bytes", 0))
        records = sum(b for _n, b in per.values())
        out[host] = {
            "up_bytes": up,
            "down_bytes": int((link.get("down") or {}).get("bytes", 0)),
            "records_bytes": records,
            "overhead_bytes": up - records,
            "by_key": {
                k: {"records": n, "bytes": b}
                for k, (n, b) in sorted(per.items(), key=lambda kv: -kv[1][1])
            },
        }
    return out
