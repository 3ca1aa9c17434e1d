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

Keys known to stay on the vehicle (``local``: an on-board AIIP's frames and their
acknowledgements, which nobody on the ground subscribes to) are listed under ``on_board`` and
left out of ``records_bytes``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from deploy.plan import GROUND, NodeSpec


def on_board_keys(on_board: dict[tuple[str, str], bool]) -> set[str]:
    """The keys of the cameras processed on board (``[[aiip]] on_board``) that stay on the
    vehicle behind its on-board router: the frames and their acknowledgements."""
    return {
        key
        for (uav, cam), on in on_board.items()
        if on
        for key in (f"uav/{uav}/cam/{cam}/frame", f"aiip/{uav}/{cam}/frame_ack")
    }


def link_usage(
    stats: dict[str, dict[str, Any]],
    specs: Sequence[NodeSpec],
    links: dict[str, Any],
    local: frozenset[str] | set[str] = frozenset(),
) -> dict[str, dict[str, Any]]:
    """``{uav: {up_bytes, down_bytes, records_bytes, overhead_bytes, by_key, on_board}}`` for
    each host with a link (``by_key``: ``{key: {records, bytes}}``, the largest first;
    ``on_board``: the same for the ``local`` keys)."""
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
        stayed = {k: v for k, v in per.items() if k in local}
        per = {k: v for k, v in per.items() if k not in local}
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
            "on_board": {k: {"records": n, "bytes": b} for k, (n, b) in sorted(stayed.items())},
        }
    return out
