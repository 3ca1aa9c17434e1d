"""A link emulator in userspace: a TCP proxy between Zenoh endpoints and the router.

This kernel has no netem, so degraded links (paper §2.3, §6: "periods of degraded bandwidth",
radio modems) are emulated by a proxy that a UAV's Zenoh session connects to instead of the
router. Per direction it applies:

- **rate**: a token bucket in bits/s (``rate_bps``; ``None`` = unlimited) with a small depth;
- **delay and jitter**: every chunk arrives ``delay_s`` + U(0, ``jitter_s``) after it was
  serialized, but never before the chunk ahead of it (TCP does not reorder, neither does this);
- **outages**: :meth:`LinkProxy.down` / :meth:`LinkProxy.up`, a schedule of ``(start, end)``
  wall seconds after :meth:`LinkProxy.start`, or random with mean up/down times (seeded). In
  ``"hold"`` mode the connections stay open and nothing passes (a radio fade: Zenoh's lease
  decides whether it gives up); in ``"reset"`` mode every connection is reset and new ones are
  refused until the link is back (a lost association);
- **partition**: connections from chosen hosts (source addresses, or names given in ``hosts``)
  are held or reset as in an outage, the others pass.

Everything can be changed while it runs (:meth:`LinkProxy.set`, :meth:`partition`, ...).

The proxy keeps its own buffers small on purpose: it reads from a socket only when the token
bucket lets the bytes go, it asks the kernel for small socket buffers, and the bytes in flight
(serialized, waiting out the delay) are bounded by the bandwidth-delay product. So a saturated
link pushes back into the sender's TCP socket and from there into Zenoh's priority queues, where
vital records overtake bulk frames; a deep proxy buffer would hide that and queue everything
first-come first-served.

It is written on asyncio's low-level socket calls (``sock_recv``/``sock_sendall``) so no
stream buffer reads ahead of the token bucket. One event-loop thread serves every connection.

Examples
--------
>>> proxy = LinkProxy(("127.0.0.1", 9), LinkParams(rate_bps=64_000, delay_s=0.1)).start()
>>> proxy.endpoint.startswith("tcp/127.0.0.1:")
True
>>> proxy.set(rate_bps=32_000)
>>> proxy.close()
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import logging
import math
import random
import socket
import struct
import threading
import time
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from typing import Any

log = logging.getLogger(__name__)

#: Bytes read from a socket at a time (also the token bucket's largest take).
CHUNK = 2048
#: Kernel socket buffer asked for on both sides of the proxy (Linux doubles it).
SOCKET_BUFFER = 2048
#: Bytes in flight per direction when the bandwidth-delay product is smaller than this.
MIN_INFLIGHT = 2048
#: Bytes in flight per direction at most (an unlimited rate with a long delay).
MAX_INFLIGHT = 1 << 20
OUTAGE_MODES = ("hold", "reset")


@dataclass(frozen=True)
class LinkParams:
    """How one link behaves (each direction alike).

    Parameters
    ----------
    rate_bps
        bits per second, or None for unlimited.
    delay_s
        one-way delay (s).
    jitter_s
        extra delay, uniform in [0, jitter_s] (s); it never reorders.
    burst_bytes
        token bucket depth (bytes); default: 50 ms of the rate, at least 1 KiB and at
        most 16 KiB.
    outage_mode
        what an outage does to the connections: ``"hold"`` or ``"reset"``.
    """

    rate_bps: float | None = None
    delay_s: float = 0.0
    jitter_s: float = 0.0
    burst_bytes: int | None = None
    outage_mode: str = "hold"

    def __post_init__(self) -> None:
        if self.rate_bps is not None and not (self.rate_bps > 0 and math.isfinite(self.rate_bps)):
            raise ValueError(f"rate_bps must be a positive number or None, got {self.rate_bps!r}")
        for name in ("delay_s", "jitter_s"):
            v = getattr(self, name)
            if not (v >= 0 and math.isfinite(v)):
                raise ValueError(f"{name} must be a number >= 0, got {v!r}")
        if self.burst_bytes is not None and not self.burst_bytes >= 1:
            raise ValueError(f"burst_bytes must be >= 1, got {self.burst_bytes!r}")
        if self.outage_mode not in OUTAGE_MODES:
            raise ValueError(f"outage_mode must be hold or reset, got {self.outage_mode!r}")

    @property
    def depth(self) -> int:
        """The token bucket's depth in bytes."""
        if self.burst_bytes is not None:
            return int(self.burst_bytes)
        if self.rate_bps is None:
            return CHUNK
        return int(max(1024, min(16384, self.rate_bps / 8 * 0.05)))

    def scaled(self, speed: float) -> LinkParams:
        """The same link seen in a run at ``speed`` × real time: rates × speed, delays ÷ speed
        (docs/deploy.md, "Links"). The bucket depth keeps its duration, so it scales too."""
        if not speed > 0:
            raise ValueError(f"speed must be positive, got {speed!r}")
        return replace(
            self,
            rate_bps=None if self.rate_bps is None else self.rate_bps * speed,
            delay_s=self.delay_s / speed,
            jitter_s=self.jitter_s / speed,
            burst_bytes=None if self.burst_bytes is None else max(1, int(self.burst_bytes)),
        )

    def inflight_cap(self) -> int:
        """Bytes one direction may hold serialized but not yet delivered."""
        if self.rate_bps is None:
            return MAX_INFLIGHT if self.delay_s + self.jitter_s > 0 else MIN_INFLIGHT
        bdp = self.rate_bps / 8 * (self.delay_s + self.jitter_s)
        return int(min(MAX_INFLIGHT, max(MIN_INFLIGHT, 1.25 * bdp + self.depth)))


@dataclass(frozen=True)
class RandomOutages:
    """Random outages: up and down times drawn from exponentials with these means (s)."""

    mean_up_s: float
    mean_down_s: float
    seed: int = 0

    def __post_init__(self) -> None:
        if not (self.mean_up_s > 0 and self.mean_down_s > 0):
            raise ValueError("mean up and down times must be positive")


@dataclass
class DirectionStats:
    bytes: int = 0
    chunks: int = 0
    max_inflight: int = 0


@dataclass
class ProxyStats:
    """What a proxy has done (``LinkProxy.stats()`` returns it as a dict)."""

    up: DirectionStats = field(default_factory=DirectionStats)  # client → upstream
    down: DirectionStats = field(default_factory=DirectionStats)  # upstream → client
    connections: int = 0
    refused: int = 0
    resets: int = 0
    outages: int = 0
    outage_s: float = 0.0


class _Bucket:
    """A token bucket in bytes whose rate and depth are read from the live parameters."""

    def __init__(self, proxy: LinkProxy) -> None:
        self._proxy = proxy
        self._tokens = 0.0
        self._t = time.monotonic()

    async def take(self, n: int) -> None:
        while True:
            p = self._proxy.params
            if p.rate_bps is None:
                return
            now = time.monotonic()
            rate = p.rate_bps / 8.0
            # the bucket holds its depth plus the chunk being taken, so a sleep that overshoots
            # does not lose tokens (the long-run rate stays the configured one)
            self._tokens = min(float(p.depth + n), self._tokens + (now - self._t) * rate)
            self._t = now
            if self._tokens >= n:
                self._tokens -= n
                return
            await asyncio.sleep(min(0.25, (n - self._tokens) / rate))


def _reset(sock: socket.socket) -> None:
    """Close with an RST (SO_LINGER 0): the peer sees its connection reset, as on a lost link."""
    with contextlib.suppress(OSError):
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    with contextlib.suppress(OSError):
        sock.close()


def _small_buffers(sock: socket.socket) -> None:
    for opt in (socket.SO_RCVBUF, socket.SO_SNDBUF):
        with contextlib.suppress(OSError):
            sock.setsockopt(socket.SOL_SOCKET, opt, SOCKET_BUFFER)
    with contextlib.suppress(OSError):
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)


class _Connection:
    """One proxied TCP connection: two pumps, each with its own bucket and in-flight queue."""

    def __init__(self, proxy: LinkProxy, client: socket.socket, peer: str) -> None:
        self.proxy = proxy
        self.client = client
        self.peer = peer
        self.upstream: socket.socket | None = None
        self.tasks: list[asyncio.Task] = []
        self.closed = False

    async def run(self) -> None:
        loop = asyncio.get_running_loop()
        up = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        _small_buffers(up)
        up.setblocking(False)
        try:
            await loop.sock_connect(up, self.proxy.upstream)
        except OSError as exc:
            log.warning("linkproxy %s: upstream %s: %s", self.proxy.name, self.proxy.upstream, exc)
            _reset(up)
            _reset(self.client)
            return
        self.upstream = up
        stats = self.proxy._stats
        self.tasks = [
            asyncio.ensure_future(self._pump(self.client, up, stats.up)),
            asyncio.ensure_future(self._pump(up, self.client, stats.down)),
        ]
        await asyncio.wait(self.tasks, return_when=asyncio.FIRST_COMPLETED)
        self.close(reset=False)

    def close(self, reset: bool) -> None:
        if self.closed:
            return
        self.closed = True
        for t in self.tasks:
            t.cancel()
        for s in (self.client, self.upstream):
            if s is None:
                continue
            if reset:
                _reset(s)
            else:
                with contextlib.suppress(OSError):
                    s.close()
        self.proxy._connections.discard(self)

    async def _pump(self, src: socket.socket, dst: socket.socket, st: DirectionStats) -> None:
        loop = asyncio.get_running_loop()
        proxy = self.proxy
        bucket = _Bucket(proxy)
        inflight: collections.deque[tuple[float, bytes]] = collections.deque()
        held = [0]  # bytes serialized, not yet delivered
        wake = asyncio.Event()
        room = asyncio.Event()
        room.set()
        last_arrival = [0.0]

        async def deliver() -> None:
            while True:
                while not inflight:
                    wake.clear()
                    await wake.wait()
                arrival, data = inflight[0]
                delay = arrival - time.monotonic()
                if delay > 0:
                    await asyncio.sleep(delay)
                await proxy._passable(self.peer)  # an outage holds what is in flight too
                await loop.sock_sendall(dst, data)
                inflight.popleft()
                held[0] -= len(data)
                st.bytes += len(data)
                st.chunks += 1
                if held[0] < proxy.params.inflight_cap():
                    room.set()

        deliverer = asyncio.ensure_future(deliver())
        try:
            while True:
                await proxy._passable(self.peer)
                await room.wait()
                p = proxy.params
                n = min(CHUNK, p.depth) if p.rate_bps is not None else CHUNK
                data = await loop.sock_recv(src, n)
                if not data:
                    # the sender closed: let what is in flight arrive, then half-close
                    while inflight:
                        await asyncio.sleep(0.01)
                    with contextlib.suppress(OSError):
                        dst.shutdown(socket.SHUT_WR)
                    return
                await bucket.take(len(data))
                p = proxy.params
                arrival = time.monotonic() + p.delay_s
                if p.jitter_s > 0:
                    arrival += proxy._rng.uniform(0.0, p.jitter_s)
                arrival = max(arrival, last_arrival[0])  # never reorder
                last_arrival[0] = arrival
                inflight.append((arrival, data))
                held[0] += len(data)
                st.max_inflight = max(st.max_inflight, held[0])
                wake.set()
                if held[0] >= p.inflight_cap():
                    room.clear()
        except (OSError, ConnectionError):
            return
        finally:
            deliverer.cancel()


class LinkProxy:
    """A TCP link emulator between clients and ``upstream`` (module docstring).

    Parameters
    ----------
    upstream
        ``(host, port)`` or a Zenoh endpoint ``tcp/host:port`` (the router).
    params
        the link's behaviour (:class:`LinkParams`).
    listen
        ``(host, port)`` to listen on (port 0: a free one; see :attr:`endpoint`).
    schedule
        outages as ``(start, end)`` wall seconds after :meth:`start`.
    random_outages
        random outages (:class:`RandomOutages`), besides the schedule.
    hosts
        names for source addresses, for :meth:`partition` by name.
    name
        for logs.
    seed
        jitter's random stream.
    """

    def __init__(
        self,
        upstream: tuple[str, int] | str,
        params: LinkParams | None = None,
        *,
        listen: tuple[str, int] = ("127.0.0.1", 0),
        schedule: Iterable[tuple[float, float]] = (),
        random_outages: RandomOutages | None = None,
        hosts: dict[str, str] | None = None,
        name: str = "link",
        seed: int = 0,
    ) -> None:
        self.upstream = parse_endpoint(upstream) if isinstance(upstream, str) else upstream
        self.params = params or LinkParams()
        self.listen_addr = listen
        self.schedule = sorted((float(a), float(b)) for a, b in schedule)
        for a, b in self.schedule:
            if not (0 <= a < b):
                raise ValueError(f"an outage must have 0 <= start < end, got ({a}, {b})")
        self.random_outages = random_outages
        self.hosts = dict(hosts or {})
        self.name = name
        self._rng = random.Random(seed)
        self._stats = ProxyStats()
        self._connections: set[_Connection] = set()
        self._down_reasons: set[str] = set()
        self._partitioned: set[str] = set()
        self._changed: asyncio.Event | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._server: socket.socket | None = None
        self._down_since: float | None = None
        self.t0 = 0.0
        self.port = 0
        self.events: list[tuple[float, str]] = []  # (s after start, what) for the summary

    # ------------------------------------------------------------------ life cycle

    def start(self) -> LinkProxy:
        srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        _small_buffers(srv)  # accepted sockets inherit the small buffers
        srv.bind(self.listen_addr)
        srv.listen(64)
        srv.setblocking(False)
        self._server = srv
        self.port = srv.getsockname()[1]
        ready = threading.Event()
        self._thread = threading.Thread(
            target=self._run, args=(ready,), name=f"linkproxy-{self.name}", daemon=True
        )
        self._thread.start()
        ready.wait(5.0)
        return self

    @property
    def endpoint(self) -> str:
        """The Zenoh endpoint clients connect to instead of the router."""
        host = self.listen_addr[0]
        return f"tcp/{'127.0.0.1' if host == '0.0.0.0' else host}:{self.port}"

    def close(self) -> None:
        loop = self._loop
        if loop is None or self._thread is None:
            return
        with contextlib.suppress(RuntimeError):
            loop.call_soon_threadsafe(self._shutdown)
        self._thread.join(timeout=5.0)
        self._loop = None

    def __enter__(self) -> LinkProxy:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ live changes

    def set(self, **changes: Any) -> None:
        """Change link parameters while running (``rate_bps=``, ``delay_s=``, ...)."""
        self.params = replace(self.params, **changes)
        self._poke()

    def down(self, mode: str | None = None, reason: str = "manual") -> None:
        """Start an outage (``mode`` as :class:`LinkParams.outage_mode`, default the params')."""
        self._call(self._go_down, reason, mode or self.params.outage_mode)

    def up(self, reason: str = "manual") -> None:
        """End the outage started with the same ``reason``."""
        self._call(self._go_up, reason)

    def partition(self, hosts: Iterable[str], mode: str | None = None) -> None:
        """Cut the connections from ``hosts`` (addresses, or names in ``hosts``) until
        :meth:`heal`."""
        addrs = {self.hosts.get(h, h) for h in hosts}
        self._call(self._set_partition, addrs, mode or self.params.outage_mode)

    def heal(self) -> None:
        self._call(self._set_partition, set(), self.params.outage_mode)

    @property
    def is_down(self) -> bool:
        return bool(self._down_reasons)

    def stats(self) -> dict[str, Any]:
        s = self._stats
        outage = s.outage_s + (
            time.monotonic() - self._down_since if self._down_since is not None else 0.0
        )
        return {
            "name": self.name,
            "up": vars(s.up).copy(),
            "down": vars(s.down).copy(),
            "connections": s.connections,
            "open_connections": len(self._connections),
            "refused": s.refused,
            "resets": s.resets,
            "outages": s.outages,
            "outage_s": outage,
            "params": {
                "rate_bps": self.params.rate_bps,
                "delay_s": self.params.delay_s,
                "jitter_s": self.params.jitter_s,
                "outage_mode": self.params.outage_mode,
            },
        }

    # ------------------------------------------------------------------ loop side

    def _call(self, fn: Any, *args: Any) -> None:
        loop = self._loop
        if loop is None:
            fn(*args)
            return
        done = threading.Event()

        def run() -> None:
            try:
                fn(*args)
            finally:
                done.set()

        loop.call_soon_threadsafe(run)
        done.wait(5.0)

    def _poke(self) -> None:
        loop, ev = self._loop, self._changed
        if loop is not None and ev is not None:
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(ev.set)

    def _note(self, what: str) -> None:
        self.events.append((time.monotonic() - self.t0, what))
        log.info("linkproxy %s: %s", self.name, what)

    def _go_down(self, reason: str, mode: str) -> None:
        if mode not in OUTAGE_MODES:
            raise ValueError(f"outage mode must be hold or reset, got {mode!r}")
        if not self._down_reasons:
            self._down_since = time.monotonic()
            self._stats.outages += 1
            self._note(f"down ({reason}, {mode})")
        self._down_reasons.add(reason)
        self._down_mode = mode
        if mode == "reset":
            for c in list(self._connections):
                self._stats.resets += 1
                c.close(reset=True)
        if self._changed is not None:
            self._changed.set()

    def _go_up(self, reason: str) -> None:
        if reason not in self._down_reasons:
            return
        self._down_reasons.discard(reason)
        if not self._down_reasons and self._down_since is not None:
            self._stats.outage_s += time.monotonic() - self._down_since
            self._down_since = None
            self._note(f"up ({reason})")
        if self._changed is not None:
            self._changed.set()

    def _set_partition(self, addrs: set[str], mode: str) -> None:
        self._partitioned = set(addrs)
        self._partition_mode = mode
        self._note(f"partition {sorted(addrs)}" if addrs else "partition healed")
        if addrs and mode == "reset":
            for c in list(self._connections):
                if c.peer in addrs:
                    self._stats.resets += 1
                    c.close(reset=True)
        if self._changed is not None:
            self._changed.set()

    def _blocked(self, peer: str) -> bool:
        return bool(self._down_reasons) or peer in self._partitioned

    async def _passable(self, peer: str) -> None:
        """Return once data from/to ``peer`` may pass."""
        while self._blocked(peer):
            assert self._changed is not None
            self._changed.clear()
            await self._changed.wait()

    def _run(self, ready: threading.Event) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        asyncio.set_event_loop(loop)
        self._changed = asyncio.Event()
        self.t0 = time.monotonic()
        self._main = loop.create_task(self._serve())
        ready.set()
        try:
            loop.run_until_complete(self._main)
        except asyncio.CancelledError:
            pass
        finally:
            for c in list(self._connections):
                c.close(reset=False)
            with contextlib.suppress(OSError):
                assert self._server is not None
                self._server.close()
            pending = asyncio.all_tasks(loop)
            for t in pending:
                t.cancel()
            with contextlib.suppress(Exception):
                loop.run_until_complete(asyncio.gather(*pending, return_exceptions=True))
            loop.close()

    def _shutdown(self) -> None:
        self._main.cancel()

    async def _serve(self) -> None:
        loop = asyncio.get_running_loop()
        aux = [asyncio.ensure_future(self._run_schedule())]
        if self.random_outages is not None:
            aux.append(asyncio.ensure_future(self._run_random(self.random_outages)))
        assert self._server is not None
        try:
            while True:
                client, addr = await loop.sock_accept(self._server)
                peer = addr[0]
                mode = getattr(self, "_down_mode", "hold")
                pmode = getattr(self, "_partition_mode", "hold")
                if (self._down_reasons and mode == "reset") or (
                    peer in self._partitioned and pmode == "reset"
                ):
                    self._stats.refused += 1
                    _reset(client)
                    continue
                client.setblocking(False)
                _small_buffers(client)
                self._stats.connections += 1
                conn = _Connection(self, client, peer)
                self._connections.add(conn)
                asyncio.ensure_future(conn.run())
        finally:
            for t in aux:
                t.cancel()

    async def _run_schedule(self) -> None:
        for i, (a, b) in enumerate(self.schedule):
            await asyncio.sleep(max(0.0, self.t0 + a - time.monotonic()))
            self._go_down(f"schedule {i}", self.params.outage_mode)
            await asyncio.sleep(max(0.0, self.t0 + b - time.monotonic()))
            self._go_up(f"schedule {i}")

    async def _run_random(self, ro: RandomOutages) -> None:
        rng = random.Random(ro.seed)
        while True:
            await asyncio.sleep(rng.expovariate(1.0 / ro.mean_up_s))
            self._go_down("random", self.params.outage_mode)
            await asyncio.sleep(rng.expovariate(1.0 / ro.mean_down_s))
            self._go_up("random")


def parse_endpoint(endpoint: str) -> tuple[str, int]:
    """``tcp/host:port``, ``tls/host:port`` or ``host:port`` → ``(host, port)``."""
    text = endpoint.split("/", 1)[1] if endpoint.startswith(("tcp/", "tls/")) else endpoint
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise ValueError(f"not a tcp endpoint host:port: {endpoint!r}")
    return host, int(port)
