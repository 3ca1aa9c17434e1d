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

The parts: :mod:`deploy.link_params` holds the parameters and counters,
:mod:`deploy.link_pipe` one connection's pumps; this module the listener, outages and
partitions. It is written on asyncio's low-level socket calls (``sock_recv``/``sock_sendall``) so no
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
import contextlib
import logging
import random
import socket
import threading
import time
from collections.abc import Iterable
from dataclasses import replace
from typing import Any

from deploy.link_params import (
    OUTAGE_MODES,
    DirectionStats,
    LinkParams,
    ProxyStats,
    RandomOutages,
    parse_endpoint,
)
from deploy.link_pipe import Connection, reset_socket, small_buffers

__all__ = [
    "DirectionStats",
    "LinkParams",
    "LinkProxy",
    "ProxyStats",
    "RandomOutages",
    "parse_endpoint",
]

log = logging.getLogger(__name__)

#: s between two looks at the outage and partition state by a pump held by them (besides the
#: wake-up each change sends)
RECHECK_S = 0.05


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
        self.counters = ProxyStats()  # what the pumps and outages did (:meth:`stats`)
        self._connections: set[Connection] = set()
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
        small_buffers(srv)  # accepted sockets inherit the small buffers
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
        s = self.counters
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
        loop = self._loop
        if loop is not None:
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(self._signal)

    def _note(self, what: str) -> None:
        self.events.append((time.monotonic() - self.t0, what))
        log.info("linkproxy %s: %s", self.name, what)

    def _go_down(self, reason: str, mode: str) -> None:
        if mode not in OUTAGE_MODES:
            raise ValueError(f"outage mode must be hold or reset, got {mode!r}")
        if not self._down_reasons:
            self._down_since = time.monotonic()
            self.counters.outages += 1
            self._note(f"down ({reason}, {mode})")
        self._down_reasons.add(reason)
        self._down_mode = mode
        if mode == "reset":
            for c in list(self._connections):
                self.counters.resets += 1
                c.close(reset=True)
        self._signal()

    def _go_up(self, reason: str) -> None:
        if reason not in self._down_reasons:
            return
        self._down_reasons.discard(reason)
        if not self._down_reasons and self._down_since is not None:
            self.counters.outage_s += time.monotonic() - self._down_since
            self._down_since = None
            self._note(f"up ({reason})")
        self._signal()

    def _set_partition(self, addrs: set[str], mode: str) -> None:
        self._partitioned = set(addrs)
        self._partition_mode = mode
        self._note(f"partition {sorted(addrs)}" if addrs else "partition healed")
        if addrs and mode == "reset":
            for c in list(self._connections):
                if c.peer in addrs:
                    self.counters.resets += 1
                    c.close(reset=True)
        self._signal()

    def _blocked(self, peer: str) -> bool:
        return bool(self._down_reasons) or peer in self._partitioned

    def _signal(self) -> None:
        """Wake every :meth:`passable` waiter: the outage or partition state changed. Each
        change sets the waiters' event and puts a fresh one in its place (nobody clears a
        shared event another waiter may still be woken by)."""
        if self._changed is not None:
            woken, self._changed = self._changed, asyncio.Event()
            woken.set()

    async def passable(self, peer: str) -> None:
        """Return once data from/to ``peer`` may pass. The state is also re-read every
        :data:`RECHECK_S`: a pump held by a cut link must never sleep through its end (one
        in ~15 partition tests, a heal left a pump asleep with its wake-up already set)."""
        while self._blocked(peer):
            assert self._changed is not None
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(self._changed.wait(), RECHECK_S)

    def jitter(self, most: float) -> float:
        return self._rng.uniform(0.0, most)

    def forget(self, connection: Connection) -> None:
        self._connections.discard(connection)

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
                    self.counters.refused += 1
                    reset_socket(client)
                    continue
                client.setblocking(False)
                small_buffers(client)
                self.counters.connections += 1
                conn = Connection(self, client, peer)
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
