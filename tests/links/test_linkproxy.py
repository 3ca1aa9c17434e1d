"""The userspace link emulator: each behaviour measured through the proxy.

Bounds are loose on purpose: they check the proxy's shaping (bytes over a window within a
factor, nothing earlier than the delay, nothing during an outage), never the machine's speed.
"""

from __future__ import annotations

import socket
import statistics
import struct
import threading
import time

import pytest

from deploy.linkproxy import LinkParams, LinkProxy, RandomOutages, parse_endpoint
from tests.links.conftest import Sink, flood, small_sender, wait_for


def _proxy(sink: Sink, params: LinkParams, **kw: object) -> LinkProxy:
    return LinkProxy(("127.0.0.1", sink.port), params, **kw).start()  # type: ignore[arg-type]


def test_params_validation_and_scaling() -> None:
    with pytest.raises(ValueError, match="rate_bps"):
        LinkParams(rate_bps=-1)
    with pytest.raises(ValueError, match="delay_s"):
        LinkParams(delay_s=-0.1)
    with pytest.raises(ValueError, match="outage_mode"):
        LinkParams(outage_mode="drop")
    p = LinkParams(rate_bps=64_000, delay_s=0.4, jitter_s=0.08).scaled(8.0)
    assert p.rate_bps == 512_000 and p.delay_s == pytest.approx(0.05)
    assert p.jitter_s == pytest.approx(0.01)
    assert parse_endpoint("tcp/10.77.0.1:7447") == ("10.77.0.1", 7447)
    with pytest.raises(ValueError):
        parse_endpoint("udp/x")


def test_rate_limits_throughput_and_pushes_back(sink: Sink) -> None:
    rate = 320_000  # bits/s = 40 kB/s
    with _proxy(sink, LinkParams(rate_bps=rate)) as proxy:
        s = small_sender(proxy.port)
        t0 = time.monotonic()
        sent = flood(s, 2.5)
        t1 = time.monotonic()
        got = sink.bytes_between(t0 + 0.5, t1)  # steady state
        measured = got * 8 / (t1 - t0 - 0.5)
        assert 0.6 * rate < measured < 1.3 * rate, measured
        # back-pressure: what the sender got rid of is what crossed plus small buffers
        assert sent - len(sink.received()) < 64 * 1024, (sent, len(sink.received()))
        assert proxy.stats()["up"]["max_inflight"] <= LinkParams(rate_bps=rate).inflight_cap()
        s.close()


def test_rate_changes_while_running(sink: Sink) -> None:
    with _proxy(sink, LinkParams(rate_bps=160_000)) as proxy:
        s = small_sender(proxy.port)
        stop = threading.Event()
        threading.Thread(target=lambda: flood(s, 4.0), daemon=True).start()
        time.sleep(1.5)
        slow = sink.bytes_between(time.monotonic() - 1.0, time.monotonic())
        proxy.set(rate_bps=640_000)
        time.sleep(1.5)
        fast = sink.bytes_between(time.monotonic() - 1.0, time.monotonic())
        stop.set()
        assert fast > 2.0 * slow, (slow, fast)  # 4x the rate: at least twice the bytes
        s.close()


def _stamped_sends(s: socket.socket, n: int, gap: float) -> list[float]:
    sent = []
    for i in range(n):
        sent.append(time.monotonic())
        s.sendall(struct.pack("!I", i) + b"y" * 60)
        time.sleep(gap)
    return sent


def _arrivals(sink: Sink, n: int) -> list[tuple[int, float]]:
    """(sequence number, arrival time) of each 64-byte message, in stream order."""
    with sink.lock:
        chunks = list(sink.conns[0])
    out, buf, offset = [], b"", 0
    for t, d in chunks:
        buf += d
        while len(buf) - offset >= 64:
            out.append((struct.unpack("!I", buf[offset : offset + 4])[0], t))
            offset += 64
    return out[:n]


def test_delay_and_jitter_without_reordering(sink: Sink) -> None:
    delay, jitter = 0.15, 0.1
    with _proxy(sink, LinkParams(delay_s=delay, jitter_s=jitter), seed=3) as proxy:
        s = small_sender(proxy.port)
        sent = _stamped_sends(s, 40, 0.01)
        assert wait_for(lambda: len(sink.received()) >= 40 * 64)
        arr = _arrivals(sink, 40)
        assert [i for i, _ in arr] == list(range(40))  # in order
        lat = [t - sent[i] for i, t in arr]
        assert min(lat) >= delay - 0.005  # never earlier than the delay
        assert statistics.median(lat) < delay + jitter + 0.25  # loose: machine load
        assert max(lat) - min(lat) > 0.2 * jitter  # the jitter is there
        s.close()


def test_scheduled_outage_holds_the_connection(sink: Sink) -> None:
    with _proxy(sink, LinkParams(outage_mode="hold"), schedule=[(0.5, 1.5)]) as proxy:
        s = small_sender(proxy.port)
        t_start = proxy.t0
        for _ in range(30):  # 3 s of one message every 0.1 s
            s.sendall(b"z" * 64)
            time.sleep(0.1)
        assert wait_for(lambda: len(sink.received()) == 30 * 64)
        during = sink.bytes_between(t_start + 0.6, t_start + 1.45)
        assert during == 0  # nothing passes during the outage
        st = proxy.stats()
        assert st["outages"] == 1 and st["resets"] == 0 and st["connections"] == 1
        assert 0.7 < st["outage_s"] < 1.5
        s.close()


def test_reset_outage_resets_and_refuses(sink: Sink) -> None:
    with _proxy(sink, LinkParams(outage_mode="reset")) as proxy:
        s = small_sender(proxy.port)
        s.sendall(b"a" * 64)
        assert wait_for(lambda: len(sink.received()) == 64)
        proxy.down()
        with pytest.raises(OSError):  # the connection was reset
            for _ in range(50):
                s.sendall(b"b" * 64)
                if s.recv(1) == b"":
                    raise ConnectionResetError
                time.sleep(0.02)
        s.close()
        with pytest.raises(OSError):  # a new one is refused (reset at once) while down
            s2 = small_sender(proxy.port)
            s2.settimeout(2.0)
            if s2.recv(1) == b"":
                raise ConnectionResetError
        proxy.up()
        s3 = small_sender(proxy.port)
        s3.sendall(b"c" * 64)
        assert wait_for(lambda: any(sink.received(i) == b"c" * 64 for i in range(3)))
        st = proxy.stats()
        assert st["resets"] >= 1 and st["refused"] >= 1
        s3.close()


def test_partition_cuts_chosen_hosts_only(sink: Sink) -> None:
    hosts = {"heliv": "127.0.0.2", "marvin": "127.0.0.1"}
    with _proxy(sink, LinkParams(), hosts=hosts) as proxy:
        a = small_sender(proxy.port, source="127.0.0.1")
        b = small_sender(proxy.port, source="127.0.0.2")
        assert wait_for(lambda: len(sink.conns) == 2)
        proxy.partition(["heliv"])
        a.sendall(b"m" * 64)
        b.sendall(b"h" * 64)
        assert wait_for(lambda: any(sink.received(i) == b"m" * 64 for i in range(2)))
        time.sleep(0.3)
        assert not any(b"h" in sink.received(i) for i in range(2))
        proxy.heal()
        assert wait_for(lambda: any(sink.received(i) == b"h" * 64 for i in range(2)))
        a.close()
        b.close()


def test_random_outages_are_seeded_and_happen(sink: Sink) -> None:
    ro = RandomOutages(mean_up_s=0.15, mean_down_s=0.1, seed=5)
    with _proxy(sink, LinkParams(), random_outages=ro) as proxy:
        time.sleep(2.0)
        st = proxy.stats()
    assert st["outages"] >= 3
    assert 0.1 < st["outage_s"] / 2.0 < 0.8  # about mean_down / (mean_up + mean_down) = 0.4
