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
import socket
from collections.abc import Sequence
from pathlib import Path

import zenoh

LEASE_MS = 2000
KEEP_ALIVE = 4
MODES = ("peer", "client", "router")


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free a moment ago (bind to port 0 and release it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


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
