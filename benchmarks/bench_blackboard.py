"""Blackboard vs raw zenoh-python: write→remote-callback latency, throughput, local read.

Both sides run in one process through an in-process router on loopback, two client sessions.
The baseline is a plain ``declare_publisher`` (congestion BLOCK) and a ``declare_subscriber``
callback that takes the payload bytes; the blackboard is ``Blackboard.write`` on the CONTROL
channel (BLOCK) and a ``watch`` callback, which includes the codec, validation, replica update
and the watch's own thread. Latency is one record in flight at a time; throughput is a burst of
records, timed from the first write to the last callback. Runs are interleaved so that machine
load hits both alike.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time

import numpy as np
import zenoh

from benchmarks.harness import Row, time_per_call
from blackboard.config import build_config
from blackboard.core import Blackboard
from blackboard.mesh import open_router
from blackboard.qos import Channel

SIZES = {"64B": 64, "64KiB": 64 * 1024}


class _Waiter:
    """Counts callbacks; ``wait(n)`` blocks until ``n`` have arrived."""

    def __init__(self) -> None:
        self.count = 0
        self.t_last = 0.0
        self.target = 0
        self.done = threading.Event()

    def __call__(self, _obj: object) -> None:
        self.count += 1
        if self.count >= self.target:
            self.t_last = time.perf_counter()
            self.done.set()

    def arm(self, n: int) -> None:
        self.done.clear()
        self.target = self.count + n

    def wait(self, timeout: float = 30.0) -> bool:
        return self.done.wait(timeout)


def _latency(send, waiter: _Waiter, n: int) -> np.ndarray:
    out = np.empty(n)
    for i in range(n):
        waiter.arm(1)
        t0 = time.perf_counter()
        send()
        if not waiter.wait(5.0):
            raise RuntimeError("benchmark record lost")
        out[i] = waiter.t_last - t0
    return out


def _throughput(send, waiter: _Waiter, n: int) -> float:
    waiter.arm(n)
    t0 = time.perf_counter()
    for _ in range(n):
        send()
    if not waiter.wait(60.0):
        raise RuntimeError(f"only {waiter.count} of {n} records arrived")
    return n / (waiter.t_last - t0)


def _raw_pair(endpoint: str, key: str):
    sessions = []
    for _ in range(2):
        conf, _ = build_config("client", (endpoint,), ())
        sessions.append(zenoh.open(conf))
    waiter = _Waiter()

    def on_sample(sample: zenoh.Sample) -> None:
        # a subscriber that never looks at the data measures nothing useful: take the bytes
        waiter(sample.payload.to_bytes())

    sub = sessions[1].declare_subscriber(key, on_sample)
    pub = sessions[0].declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
    return sessions, pub, sub, waiter


def _reader_main(mode: str, endpoint: str, key: str, n: int) -> int:
    """Child process: count ``n`` records on ``key``; print seconds from the first to the last."""
    first: list[float] = []
    done = threading.Event()
    count = [0]

    def hit() -> None:
        count[0] += 1
        if count[0] == 1:
            first.append(time.perf_counter())
        if count[0] == n:
            first.append(time.perf_counter())
            done.set()

    if mode == "raw":
        conf, _ = build_config("client", (endpoint,), ())
        session = zenoh.open(conf)
        sub = session.declare_subscriber(key, lambda s: (s.payload.to_bytes(), hit()))
    else:
        bb = Blackboard.open("bench", f"xreader{os.getpid()}", mode="client", connect=(endpoint,))
        # seq 1 is the writer's first record (before the burst; a late joiner gets it from
        # the writer's cache): it is not part of the burst
        sub = bb.watch(key, lambda r: hit() if r.seq > 1 else None, maxsize=n + 100)
    print("ready", flush=True)
    ok = done.wait(30)
    print(f"{first[1] - first[0] if ok else -1.0:.9f}", flush=True)
    if mode != "raw":
        sub.close()
        bb.close()
    else:
        sub.undeclare()
        session.close()
    return 0


def _cross_process(mode: str, endpoint: str, key: str, send, n: int, prime=None) -> float:
    """Throughput (records/s) seen by a reader in another process (no shared GIL).

    ``prime`` (the blackboard's first write: the slot's claim and publisher) runs once the
    reader is subscribed, and a moment before the burst, so that the burst alone is timed.
    """
    child = subprocess.Popen(
        [sys.executable, "-m", "benchmarks.bench_blackboard", mode, endpoint, key, str(n)],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        if child.stdout.readline().strip() != "ready":
            raise RuntimeError("benchmark reader did not start")
        time.sleep(0.5)  # subscriptions reach the writer through the router
        if prime is not None:
            prime()
            time.sleep(0.3)
        for _ in range(n):
            send()
        elapsed = float(child.stdout.readline())
        if elapsed <= 0:
            raise RuntimeError("benchmark reader lost records")
        return (n - 1) / elapsed
    finally:
        try:
            child.wait(40)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()


def run(quick: bool) -> list[Row]:
    n_lat = 300 if quick else 2000
    reps = 4 if quick else 9  # best of interleaved runs: these machines are noisy
    n_thr = {"64B": 10000 if quick else 30000, "64KiB": 2000 if quick else 5000}
    router, endpoints = open_router()
    ep = endpoints[0]
    rows: list[Row] = []
    try:
        sessions, pub, sub, raw_w = _raw_pair(ep, "bench/raw")
        a = Blackboard.open("bench", "writer", mode="client", connect=(ep,))
        b = Blackboard.open("bench", "reader", mode="client", connect=(ep,))
        bb_w = _Waiter()
        # a burst bigger than the default watch ring would lose its oldest records (by design,
        # a slow watcher never stalls a writer); size the ring for the burst
        b.watch("bench/bb", bb_w, maxsize=max(n_thr.values()) + 100)
        time.sleep(0.3)  # let subscriptions propagate through the router
        for label, size in SIZES.items():
            payload = bytes(np.random.default_rng(size).integers(0, 256, size, dtype=np.uint8))

            def raw_send(p=payload):
                pub.put(p)

            def bb_send(p=payload):
                a.write("bench/bb", p, channel=Channel.CONTROL)

            # warm up both paths (declarations, caches, first-write claim)
            _latency(raw_send, raw_w, 20)
            _latency(bb_send, bb_w, 20)
            # interleave the measurements so machine load hits both alike
            raw_lat, bb_lat = [], []
            for _ in range(4):
                raw_lat.append(_latency(raw_send, raw_w, n_lat // 4))
                bb_lat.append(_latency(bb_send, bb_w, n_lat // 4))
            rl, bl = np.concatenate(raw_lat) * 1e6, np.concatenate(bb_lat) * 1e6
            for q in (50, 99):
                rows.append(
                    Row.compare(
                        f"write→remote callback latency p{q} {label}",
                        float(np.percentile(bl, q)),
                        "us",
                        "raw zenoh put/subscribe",
                        float(np.percentile(rl, q)),
                    )
                )
            n = n_thr[label]
            raw_t, bb_t = [], []
            for _ in range(reps):
                raw_t.append(_throughput(raw_send, raw_w, n))
                bb_t.append(_throughput(bb_send, bb_w, n))
            rows.append(
                Row.compare(
                    f"throughput {label} (BLOCK)",
                    max(bb_t),
                    "msg/s",
                    "raw zenoh put/subscribe",
                    max(raw_t),
                )
            )
        # the same bursts with the reader in another process: no GIL shared with the writer
        xpub = sessions[0].declare_publisher(
            "bench/xraw", congestion_control=zenoh.CongestionControl.BLOCK
        )
        for label, size in SIZES.items():
            payload = bytes(size)
            n = n_thr[label]
            raw_x, bb_x, bb_l = [], [], []
            for rep in range(reps):  # interleaved, best of each: machine load hits all alike
                raw_x.append(
                    _cross_process("raw", ep, "bench/xraw", lambda p=payload: xpub.put(p), n)
                )
                # a fresh slot: the reader subscribes before the first write, as above
                slot = f"xp{label}-{rep}"
                bb_x.append(
                    _cross_process(
                        "bb",
                        ep,
                        slot,
                        lambda p=payload, k=slot: a.write(k, p),
                        n,
                        prime=lambda p=payload, k=slot: a.write(k, p),
                    )
                )
                # the same, but the reader joins after the writer's first record
                late = f"xl{label}-{rep}"
                a.write(late, payload)
                bb_l.append(
                    _cross_process("bblate", ep, late, lambda p=payload, k=late: a.write(k, p), n)
                )
            rows.append(
                Row.compare(
                    f"throughput {label} (BLOCK, reader in another process)",
                    max(bb_x),
                    "msg/s",
                    "raw zenoh put/subscribe",
                    max(raw_x),
                )
            )
            rows.append(
                Row.compare(
                    f"throughput {label} (BLOCK, other process, reader joined late)",
                    max(bb_l),
                    "msg/s",
                    "raw zenoh put/subscribe",
                    max(raw_x),
                )
            )
        xpub.undeclare()
        b.read("bench/bb")
        t_read = time_per_call(lambda: b.read("bench/bb"), min_time=0.2 if quick else 1.0)
        t_dict = time_per_call(lambda: b._records.get("bench/bb"), min_time=0.2 if quick else 1.0)
        rows.append(
            Row.compare("local read", t_read * 1e6, "us", "dict.get of the replica", t_dict * 1e6)
        )
        rows.append(Row.compare("local read vs 5 us target", t_read * 1e6, "us", "target", 5.0))
        a.close()
        b.close()
        sub.undeclare()
        pub.undeclare()
        for s in sessions:
            s.close()
    finally:
        router.close()
    return rows


if __name__ == "__main__":
    sys.exit(_reader_main(sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])))
