"""Helpers for the link tests: a TCP sink that timestamps what it receives, and a sender whose
own socket buffer is small (so the proxy's shaping, not the kernel, sets the pace)."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator

import pytest


class Sink:
    """Accepts connections and records ``(monotonic time, bytes so far, data)`` per connection."""

    def __init__(self) -> None:
        self.srv = socket.socket()
        self.srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.srv.bind(("127.0.0.1", 0))
        self.srv.listen(16)
        self.port = self.srv.getsockname()[1]
        self.lock = threading.Lock()
        self.conns: list[list[tuple[float, bytes]]] = []
        self.closed: list[bool] = []
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self) -> None:
        while True:
            try:
                c, _ = self.srv.accept()
            except OSError:
                return
            with self.lock:
                self.conns.append([])
                self.closed.append(False)
                i = len(self.conns) - 1
            threading.Thread(target=self._read, args=(c, i), daemon=True).start()

    def _read(self, c: socket.socket, i: int) -> None:
        while True:
            try:
                d = c.recv(65536)
            except OSError:
                d = b""
            if not d:
                with self.lock:
                    self.closed[i] = True
                return
            with self.lock:
                self.conns[i].append((time.monotonic(), d))

    def received(self, i: int = 0) -> bytes:
        with self.lock:
            return b"".join(d for _, d in self.conns[i]) if i < len(self.conns) else b""

    def bytes_between(self, t0: float, t1: float, i: int = 0) -> int:
        with self.lock:
            return sum(len(d) for t, d in self.conns[i] if t0 <= t < t1)

    def close(self) -> None:
        self.srv.close()


@pytest.fixture
def sink() -> Iterator[Sink]:
    s = Sink()
    yield s
    s.close()


def small_sender(port: int, source: str = "127.0.0.1") -> socket.socket:
    s = socket.socket()
    s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4096)
    s.bind((source, 0))
    s.connect(("127.0.0.1", port))
    return s


def flood(s: socket.socket, seconds: float, chunk: int = 4096) -> int:
    """Send as fast as the socket takes it for ``seconds``; returns bytes accepted."""
    s.setblocking(False)
    end = time.monotonic() + seconds
    sent = 0
    block = b"x" * chunk
    while time.monotonic() < end:
        try:
            sent += s.send(block)
        except BlockingIOError:
            time.sleep(0.002)
        except OSError:
            break
    return sent


def wait_for(cond, timeout: float = 15.0) -> bool:  # noqa: ANN001 - test helper
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.01)
    return cond()
