"""How fast the blackboard recovers from the two network faults of the fault profiles.

- **Router restart** (``kill-router``): a router *process* (``comets router``) is killed with
  ``kill -9`` and started again on the same endpoint after ``down_s``; a fleet of client nodes
  keeps writing a CONTROL heartbeat meanwhile. Measured: seconds from the restart until every
  client has again received a heartbeat from every other (every client is back).
- **Partition heal** (``partition``): UAV nodes, each behind its own
  :class:`deploy.linkproxy.LinkProxy`, are cut from the ground (held connections, as the
  profile does) for ``cut_s``, longer than the lease, so both sides see the other leave. All
  keep writing telemetry and control meanwhile. Measured: seconds from the heal until every
  replica (the ground's and each UAV's) holds, for every slot of every other node, a record at
  least as new as the one its writer had written at the heal (every replica agrees).

Both are wall-clock figures of real Zenoh sessions on loopback; ``comets bench links`` gives
them as rows against the issue's bounds (5 s and 3 s).
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from collections.abc import Callable

import zenoh

from blackboard import Blackboard, Channel
from blackboard.config import build_config, free_port
from deploy.linkproxy import LinkParams, LinkProxy, parse_endpoint

MISSION = "bench-recovery"
BEAT = 0.05  # s between a node's heartbeats


def _router(endpoint: str) -> subprocess.Popen:
    proc = subprocess.Popen(
        [sys.executable, "-m", "deploy", "router", "--listen", endpoint],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    if endpoint not in (proc.stdout.readline() if proc.stdout else ""):
        proc.kill()
        raise RuntimeError(f"router on {endpoint} did not start")
    return proc


def _writers(
    boards: list[Blackboard], write: Callable[[Blackboard, int], None], failed: list[str]
) -> Callable[[], None]:
    """Each board calls ``write(board, i)`` every BEAT s on its own thread; returns stop().

    A write that raises (the link may be cut) is recorded in ``failed`` and the loop goes on:
    the figure is how the fleet recovers, so a writer must outlive the fault.
    """
    stop = threading.Event()

    def loop(bb: Blackboard) -> None:
        i = 0
        while not stop.wait(BEAT):
            i += 1
            try:
                write(bb, i)
            except Exception as exc:  # noqa: BLE001 - recorded, see the docstring
                failed.append(f"{bb.node}: {exc}")

    threads = [threading.Thread(target=loop, args=(b,), daemon=True) for b in boards]
    for t in threads:
        t.start()

    def halt() -> None:
        stop.set()
        for t in threads:
            t.join(2.0)

    return halt


def router_restart_rejoin(
    clients: int = 3, down_s: float = 2.0, timeout: float = 30.0
) -> dict[str, float]:
    """Seconds from a killed router's restart until every client hears every other again.

    Returns ``{"seconds": s, "failed_writes": n}``; ``seconds`` is NaN if some client was not
    back within ``timeout``.
    """
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = _router(endpoint)
    names = [f"c{i}" for i in range(clients)]
    boards = [Blackboard.open(MISSION, n, mode="client", connect=endpoint) for n in names]
    heard: dict[tuple[str, str], float] = {}  # (listener, writer) -> last arrival (monotonic)
    lock = threading.Lock()
    for bb in boards:

        def on_beat(rec, me=bb.node) -> None:
            with lock:
                heard[(me, rec.writer)] = time.monotonic()

        bb.watch("fleet/*/beat", on_beat)
    failed: list[str] = []
    halt = _writers(
        boards, lambda bb, i: bb.write(f"fleet/{bb.node}/beat", i, Channel.CONTROL), failed
    )
    pairs = [(a, b) for a in names for b in names if a != b]
    try:
        _wait(lambda: all(p in heard for p in pairs), timeout)
        router.kill()
        router.wait()
        time.sleep(down_s)
        router = _router(endpoint)
        back = time.monotonic()

        def all_back() -> bool:
            with lock:
                return all(heard.get(p, 0.0) > back for p in pairs)

        ok = _wait(all_back, timeout)
        seconds = (max(heard[p] for p in pairs) - back) if ok else float("nan")
        return {"seconds": seconds, "failed_writes": float(len(failed))}
    finally:
        halt()
        for bb in boards:
            bb.close()
        router.kill()
        router.wait()


def partition_heal_agreement(
    uavs: int = 3, cut_s: float = 20.0, timeout: float = 30.0
) -> dict[str, float]:
    """Seconds from the heal of a ``cut_s`` partition until every replica is as new as its
    writers were at the heal.

    Returns ``{"seconds": s, "failed_writes": n}``; ``seconds`` is NaN if the replicas did not
    agree within ``timeout``.
    """
    conf, listen = build_config("router")
    router = zenoh.open(conf)
    up = parse_endpoint(listen[0])
    proxies = [
        LinkProxy(up, LinkParams(rate_bps=2e6, delay_s=0.01), name=f"u{i}").start()
        for i in range(uavs)
    ]
    ground = Blackboard.open(MISSION, "ground", mode="client", connect=listen[0])
    fleet = [
        Blackboard.open(MISSION, f"u{i}", mode="client", connect=p.endpoint)
        for i, p in enumerate(proxies)
    ]
    boards = [ground, *fleet]
    for bb in boards:
        bb.replicate("fleet/**")

    newest: dict[str, int] = {}  # slot -> the last seq its writer wrote
    lock = threading.Lock()

    def write(bb: Blackboard, i: int) -> None:
        for what, channel in (("pose", Channel.TELEMETRY), ("event", Channel.CONTROL)):
            if what == "pose" or i % 5 == 0:
                key = f"fleet/{bb.node}/{what}"
                seq = bb.write(key, {"i": i}, channel)
                with lock:
                    newest[key] = seq

    failed: list[str] = []
    halt = _writers(boards, write, failed)
    slots = [(b.node, f"fleet/{b.node}/{what}") for b in boards for what in ("pose", "event")]

    def agree(at_least: dict[str, int]) -> bool:
        for bb in boards:
            for writer, key in slots:
                rec = bb.read(key)
                if writer != bb.node and (rec is None or rec.seq < at_least.get(key, 1)):
                    return False
        return True

    try:
        if not _wait(lambda: agree({}), timeout):
            raise RuntimeError("the fleet never converged before the partition")
        for p in proxies:
            p.down("hold", "partition")
        time.sleep(cut_s)
        with lock:
            at_heal = dict(newest)
        for p in proxies:
            p.up("partition")
        healed = time.monotonic()
        ok = _wait(lambda: agree(at_heal), timeout, poll=0.01)
        seconds = (time.monotonic() - healed) if ok else float("nan")
        return {"seconds": seconds, "failed_writes": float(len(failed))}
    finally:
        halt()
        for bb in boards:
            bb.close()
        for p in proxies:
            p.close()
        router.close()


def _wait(cond: Callable[[], bool], timeout: float, poll: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(poll)
    return cond()
