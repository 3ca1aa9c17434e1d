"""One proxied TCP connection of a link (:class:`deploy.linkproxy.LinkProxy`): two pumps, each
with a token bucket and a bounded in-flight queue that delivers every chunk after the link's
delay, in order, and holds while the link is down or partitioned for this peer."""

from __future__ import annotations

import asyncio
import collections
import contextlib
import logging
import socket
import struct
import time
from typing import Protocol

from deploy.link_params import CHUNK, SOCKET_BUFFER, DirectionStats, LinkParams, ProxyStats

log = logging.getLogger(__name__)


class Link(Protocol):
    """What a connection needs from the link it runs on."""

    name: str  # for logs
    upstream: tuple[str, int]  # where the connection goes
    params: LinkParams  # read at every chunk: live changes apply at once
    counters: ProxyStats  # the link's counters the pumps add to

    def jitter(self, most: float) -> float:
        """A delay in ``[0, most]`` s from the link's seeded stream."""
        ...

    async def passable(self, peer: str) -> None:
        """Return once data from/to ``peer`` may pass (no outage, no partition)."""
        ...

    def forget(self, connection: Connection) -> None:
        """``connection`` is closed."""
        ...


class TokenBucket:
    """A token bucket in bytes whose rate and depth are read from the live parameters."""

    def __init__(self, link: Link) -> None:
        self._link = link
        self._tokens = 0.0
        self._t = time.monotonic()

    async def take(self, n: int) -> None:
        while True:
            p = self._link.params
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


def reset_socket(sock: socket.socket) -> None:
    """Close with an RST (SO_LINGER 0): the peer sees its connection reset, as on a lost link."""
    with contextlib.suppress(OSError):
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    with contextlib.suppress(OSError):
        sock.close()


def small_buffers(sock: socket.socket) -> None:
    """Small kernel buffers and no Nagle: a saturated link pushes back into the sender."""
    for opt in (socket.SO_RCVBUF, socket.SO_SNDBUF):
        with contextlib.suppress(OSError):
            sock.setsockopt(socket.SOL_SOCKET, opt, SOCKET_BUFFER)
    with contextlib.suppress(OSError):
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)


class Connection:
    """One proxied TCP connection: two pumps, each with its own bucket and in-flight queue."""

    def __init__(self, link: Link, client: socket.socket, peer: str) -> None:
        self.link = link
        self.client = client
        self.peer = peer
        self.upstream: socket.socket | None = None
        self.tasks: list[asyncio.Task] = []
        self.closed = False

    async def run(self) -> None:
        loop = asyncio.get_running_loop()
        up = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        small_buffers(up)
        up.setblocking(False)
        try:
            await loop.sock_connect(up, self.link.upstream)
        except OSError as exc:
            log.warning("linkproxy %s: upstream %s: %s", self.link.name, self.link.upstream, exc)
            reset_socket(up)
            reset_socket(self.client)
            return
        self.upstream = up
        stats = self.link.counters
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
                reset_socket(s)
            else:
                with contextlib.suppress(OSError):
                    s.close()
        self.link.forget(self)

    async def _pump(self, src: socket.socket, dst: socket.socket, st: DirectionStats) -> None:
        loop = asyncio.get_running_loop()
        link = self.link
        bucket = TokenBucket(link)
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
                await link.passable(self.peer)  # an outage holds what is in flight too
                await loop.sock_sendall(dst, data)
                inflight.popleft()
                held[0] -= len(data)
                st.bytes += len(data)
                st.chunks += 1
                if held[0] < link.params.inflight_cap():
                    room.set()

        deliverer = asyncio.ensure_future(deliver())
        try:
            while True:
                await link.passable(self.peer)
                await room.wait()
                p = link.params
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
                p = link.params
                arrival = time.monotonic() + p.delay_s
                if p.jitter_s > 0:
                    arrival += link.jitter(p.jitter_s)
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
