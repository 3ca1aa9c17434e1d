"""An in-process mesh: one router session plus client blackboard nodes, all on loopback.

The mission runs many nodes in one process; tests need several nodes quickly. A router in the
middle means nodes need no listen port of their own and see each other through one hop::

    with Mesh("lousa") as mesh:
        a = mesh.node("dacle")
        b = mesh.node("heliv")
"""

from __future__ import annotations

import logging
from typing import Any

import zenoh

from blackboard.config import build_config, free_port
from blackboard.core import Blackboard
from blackboard.lifecycle import close_at_exit

log = logging.getLogger("blackboard")


def open_router(listen: str | list[str] | tuple[str, ...] | None = None) -> tuple[Any, list[str]]:
    """A bare Zenoh router session (no blackboard node) and the endpoints it listens on."""
    if not listen:
        listen = [f"tcp/127.0.0.1:{free_port()}"]
    conf, endpoints = build_config("router", (), listen)
    return zenoh.open(conf), endpoints


class Mesh:
    """A router plus blackboard nodes created on demand (clients of the router by default)."""

    def __init__(self, mission: str, *, listen: str | None = None) -> None:
        self.mission = mission
        self.router, self.endpoints = open_router(listen)
        self.endpoint = self.endpoints[0]
        self.nodes: dict[str, Blackboard] = {}
        close_at_exit(self)

    def node(self, name: str, mode: str = "client", **kwargs: Any) -> Blackboard:
        """Open (or return the already open) node ``name`` connected to the mesh router."""
        bb = self.nodes.get(name)
        if bb is None:
            bb = Blackboard.open(self.mission, name, mode=mode, connect=(self.endpoint,), **kwargs)
            self.nodes[name] = bb
        return bb

    def close(self) -> None:
        for bb in list(self.nodes.values()):
            bb.close()
        self.nodes.clear()
        try:
            self.router.close()
        except Exception as exc:  # closed already (at exit, after the caller did)
            log.debug("mesh %s: router close: %s", self.mission, exc)

    def __enter__(self) -> Mesh:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
