"""Delivery accounting: did every consumer get what it must? (``summary.json`` ``messages``).

Each node's final counters (``stats/<node>``) carry its blackboard's :meth:`ledger
<blackboard.Blackboard.ledger>`: the records it wrote and those each of its watches delivered,
per slot. What was *written* on a slot is what its writers say, or, when more (a writer killed
with ``kill -9`` never reports), what the monitor's recorder watch (``**``, next to the router,
never behind an emulated link) saw reach the router.

Per channel class and per consumer:

- ``expected``: records on the slots a consumer watches (the monitor's count of each such slot);
- ``received``: records its watches delivered, each slot counted once per consumer;
- ``lost``: ``expected - received`` (never negative) after recovery.

DACLE keeps its inputs in its journal across a ``kill -9``: its ``received`` control count is
what its (recovered) core accepted or rejected, over every incarnation, instead of the last
incarnation's deliveries. Keys of the launcher's own bookkeeping (``launch/``, ``stats/``) are
left out: they are written while the nodes shut down.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING, Any

from blackboard.board import Board

if TYPE_CHECKING:  # the concrete board: its session and ledger
    from blackboard import Blackboard

log = logging.getLogger(__name__)

CHANNELS = ("control", "telemetry", "bulk")
#: Slots that are no consumer's business (the launcher's shutdown bookkeeping).
IGNORED_PREFIXES = ("launch/", "stats/")
#: The reference watch in the monitor's ledger (the recorder's).
REFERENCE = "**"


def key_matches(expr: str, key: str) -> bool:
    """Zenoh key-expression inclusion for the forms used here (``*`` one chunk, ``**`` any).

    Examples
    --------
    >>> key_matches("uav/*/pose", "uav/heliv/pose"), key_matches("**", "a/b")
    (True, True)
    >>> key_matches("aiip/*/*/measures", "aiip/heliv/ir/view")
    False
    """
    e, k = expr.split("/"), key.split("/")

    def go(i: int, j: int) -> bool:
        if i == len(e):
            return j == len(k)
        if e[i] == "**":
            return any(go(i + 1, jj) for jj in range(j, len(k) + 1))
        if j == len(k):
            return False
        return (e[i] == "*" or e[i] == k[j]) and go(i + 1, j + 1)

    return go(0, 0)


def wait_quiet(
    bb: Board,
    keyexpr: str | tuple[str, ...],
    *,
    quiet: float = 1.0,
    timeout: float = 15.0,
    busy: Any = None,
) -> bool:
    """Free-running end: wait until no record on ``keyexpr`` (one or several) arrived for
    ``quiet`` wall seconds (measures of frames still crossing a slow link, still to reach
    DACLE before the nodes stop); False if it was still busy after ``timeout``. While
    ``busy()`` is true (a link is down) the quiet does not count."""
    import threading
    import time

    last = [time.monotonic()]
    lock = threading.Lock()

    def seen(_rec: Any) -> None:
        with lock:
            last[0] = time.monotonic()

    exprs = (keyexpr,) if isinstance(keyexpr, str) else keyexpr
    watches = [bb.watch(e, seen) for e in exprs]
    try:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if busy is not None and busy():
                seen(None)
            with lock:
                idle = time.monotonic() - last[0]
            if idle >= quiet:
                return True
            time.sleep(0.05)
        return False
    finally:
        for w in watches:
            w.close()


def final_counters(bb: Blackboard, node: Any = None) -> dict[str, Any]:
    """A node's final counters: its blackboard's stats and ledger, and the node's own stats
    (DACLE's journal-backed counts) when it has them."""
    out = bb.stats() | {"ledger": bb.ledger()}
    stats = getattr(node, "stats", None)
    if callable(stats):
        try:
            out["node"] = stats()
        except Exception as exc:  # noqa: BLE001 - counters are a report, never a failure
            log.warning("the node's own counters failed: %s", exc)
    return out


def _dacle_received(stats: dict[str, Any]) -> int | None:
    node = stats.get("dacle", stats.get("node"))  # launched: "dacle" (its core's counters)
    if not isinstance(node, dict) or not isinstance(node.get("counts"), dict):
        return None
    counts = node["counts"]
    accepted = sum(v for k, v in counts.items() if k.startswith("accepted:"))
    return int(accepted + node.get("rejected", 0))


def delivery(stats: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """``{channel: {"expected", "lost", "consumers": {node: {expected, received, lost}}}}``
    from the nodes' final counters (empty when no node reported a ledger)."""
    ref = (stats.get("monitor", {}).get("ledger") or {}).get("watches", {}).get(REFERENCE, {})
    written: dict[str, tuple[str, int]] = {}
    for st in stats.values():  # what the writers say they wrote (a killed one says nothing)
        for key, (ch, n) in ((st.get("ledger") or {}).get("written") or {}).items():
            written[key] = (ch, written.get(key, (ch, 0))[1] + int(n))
    for key, (ch, n) in ref.items():  # ... and what reached the router
        if n > written.get(key, (ch, 0))[1]:
            written[key] = (ch, int(n))
    written = {k: v for k, v in written.items() if not k.startswith(IGNORED_PREFIXES)}
    if not written:
        return {}
    out: dict[str, dict[str, Any]] = {
        ch: {"expected": 0, "lost": 0, "consumers": {}} for ch in CHANNELS
    }
    for node, st in sorted(stats.items()):
        ledger = st.get("ledger")
        if node == "monitor" or not isinstance(ledger, dict):
            continue
        own = set(ledger.get("written", {}))
        watches = ledger.get("watches", {})
        per = {ch: [0, 0] for ch in CHANNELS}
        for key, (ch, n) in written.items():
            if key in own:
                continue
            exprs = [w for w in watches if key_matches(w, key)]
            if not exprs:
                continue
            got = max(watches[w].get(key, [ch, 0])[1] for w in exprs)
            per[ch][0] += n
            per[ch][1] += min(got, n)
        if node == "dacle":
            recv = _dacle_received(st)
            if recv is not None:
                per["control"][1] = min(per["control"][0], max(per["control"][1], recv))
        for ch, (exp, rec) in per.items():
            if exp == 0:
                continue
            lost = max(0, exp - rec)
            out[ch]["consumers"][node] = {"expected": exp, "received": rec, "lost": lost}
            out[ch]["expected"] += exp
            out[ch]["lost"] += lost
    return out
