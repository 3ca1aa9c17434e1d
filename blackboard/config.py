"""Zenoh session configuration for a blackboard node: explicit loopback endpoints, no multicast.

Defaults chosen here (each can be overridden by a Zenoh json5 file, see :func:`build_config`):

- ``scouting.multicast.enabled: false`` — endpoints are explicit, nothing is discovered by UDP.
- ``timestamping.enabled: true`` — every put carries an HLC timestamp (needed by the
  AdvancedPublisher cache).
- ``transport.link.tx.lease: 2000`` ms with ``keep_alive: 4`` — a silently dead peer (kill -9)
  is seen as leaving within ~2 s instead of the default 10 s.
- peer mode without ``listen``: a free loopback TCP port is picked so that other peers can
  connect to this one (peers do not forward for each other).
"""

from __future__ import annotations

import json
import random
import socket
import threading
from collections.abc import Sequence
from pathlib import Path

import zenoh

LEASE_MS = 2000
KEEP_ALIVE = 4
MODES = ("peer", "client", "router")


#: ports :func:`free_port` handed out in this process (never handed out twice)
_handed_out: set[int] = set()
_port_lock = threading.Lock()
#: how far below the kernel's ephemeral range :func:`free_port` looks
PORT_SPAN = 12000


def _ephemeral_low() -> int:
    """The first port of the kernel's ephemeral range (Linux's default if it cannot be read)."""
    try:
        return int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return 32768


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free a moment ago, and that this process has not handed out before.

    It is taken at random below the kernel's ephemeral range: a socket bound to port 0, or an
    outgoing connection, cannot then take it before its user binds it. Measured: a launch gave
    two vehicles' on-board routers the same port from two binds to port 0 (the second router
    could not listen). The choice is not part of any seeded result (a system random source).
    """
    low = _ephemeral_low()
    pick = random.SystemRandom()
    with _port_lock:
        for _ in range(200):
            port = pick.randrange(max(1024, low - PORT_SPAN), low) if low > 2048 else 0
            with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
                try:
                    s.bind((host, port))
                except OSError:
                    continue
                got = int(s.getsockname()[1])
            if got not in _handed_out:
                _handed_out.add(got)
                return got
    raise OSError(f"no free TCP port on {host}")


def _endpoints(value: str | Sequence[str] | None) -> list[str]:
    if value is None:
        return []
    if isinstance(value, str):
        return [value]
    return [str(v) for v in value]


def build_config(
    mode: str,
    connect: str | Sequence[str] | None = (),
    listen: str | Sequence[str] | None = (),
    config_file: str | Path | None = None,
) -> tuple[zenoh.Config, list[str]]:
    """The session config and the listen endpoints actually used.

    Values in ``config_file`` win over the defaults above; ``connect``/``listen`` given here win
    over the file (they are the caller's explicit choice).
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    connect_l = _endpoints(connect)
    listen_l = _endpoints(listen)
    if mode == "client" and not connect_l and config_file is None:
        raise ValueError("client mode needs at least one connect endpoint (a router)")
    if mode == "peer" and not listen_l and config_file is None:
        listen_l = [f"tcp/127.0.0.1:{free_port()}"]
    if mode == "router" and not listen_l and config_file is None:
        listen_l = [f"tcp/127.0.0.1:{free_port()}"]

    defaults: dict[str, object] = {
        "mode": mode,
        "scouting/multicast/enabled": False,
        "timestamping/enabled": True,
        "transport/link/tx/lease": LEASE_MS,
        "transport/link/tx/keep_alive": KEEP_ALIVE,
    }
    if config_file is not None:
        conf = zenoh.Config.from_file(str(config_file))
        pristine = zenoh.Config()
        for key, value in defaults.items():
            # apply a default only where the file left zenoh's own default in place
            if conf.get_json(key) == pristine.get_json(key):
                conf.insert_json5(key, json.dumps(value))
    else:
        conf = zenoh.Config()
        for key, value in defaults.items():
            conf.insert_json5(key, json.dumps(value))
    if connect_l:
        conf.insert_json5("connect/endpoints", json.dumps(connect_l))
    if listen_l:
        conf.insert_json5("listen/endpoints", json.dumps(listen_l))
    if not listen_l:
        found = json.loads(conf.get_json("listen/endpoints"))
        if isinstance(found, dict):  # zenoh's per-mode form {"peer": [...], "router": [...]}
            found = found.get(mode, [])
        listen_l = [str(e) for e in found or []]
    return conf, listen_l
