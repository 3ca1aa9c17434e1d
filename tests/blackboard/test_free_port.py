"""free_port: a free loopback port, never the same twice in a process, outside the kernel's
ephemeral range (a launch once gave two on-board routers the same port)."""

from __future__ import annotations

import socket

from blackboard.config import _ephemeral_low, free_port


def test_free_ports_are_distinct_bindable_and_below_the_ephemeral_range() -> None:
    ports = [free_port() for _ in range(300)]
    assert len(set(ports)) == len(ports)
    assert all(p < _ephemeral_low() for p in ports)
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", ports[-1]))  # still free
