"""Membership: which nodes of the mission are alive, from their liveliness tokens.

Each node holds the token ``@bb/node/<node>``; a node whose process dies or whose link goes
silent for the lease (2 s) loses it, and every other node sees it leave.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Any

import zenoh

from blackboard.keys import node_token
from blackboard.lifecycle import undeclare

log = logging.getLogger("blackboard")

#: how long opening a node waits for the current membership (s)
INITIAL_MEMBERSHIP_TIMEOUT = 0.5


class Membership:
    """The live nodes of a mission as one node sees them, and its join/leave callbacks."""

    def __init__(self, session: zenoh.Session, prefix: str, node: str, *, announce: bool) -> None:
        self.node = node
        self._prefix = prefix
        self._nodes: set[str] = set()
        self._callbacks: list[Callable[[str, str], Any]] = []
        self._lock = threading.Lock()
        self._stopped = False
        live = session.liveliness()
        self._sub = live.declare_subscriber(node_token(prefix, "*"), self._on_sample, history=True)
        self._token = live.declare_token(node_token(prefix, node)) if announce else None
        # the current membership, synchronously, so nodes() is meaningful right after open
        try:
            for reply in live.get(node_token(prefix, "*"), timeout=INITIAL_MEMBERSHIP_TIMEOUT):
                if reply.ok is not None:
                    self._event("join", str(reply.ok.key_expr).rsplit("/", 1)[-1])
        except Exception as exc:  # membership still arrives through the subscriber
            log.debug("liveliness get failed: %s", exc)

    def alive(self, node: str) -> bool:
        """Whether ``node`` holds its liveliness token."""
        return node in self._nodes

    def nodes(self) -> set[str]:
        """Names of the live nodes (including this one when it announces itself)."""
        with self._lock:
            return set(self._nodes)

    def on_nodes(self, callback: Callable[[str, str], Any]) -> None:
        """Call ``callback(event, node)`` on joins and leaves; live nodes are joins at once."""
        with self._lock:
            self._callbacks.append(callback)
            present = sorted(self._nodes)
        for node in present:
            try:
                callback("join", node)
            except Exception:
                log.exception("on_nodes callback failed")

    def _on_sample(self, sample: zenoh.Sample) -> None:
        node = str(sample.key_expr).rsplit("/", 1)[-1]
        self._event("join" if sample.kind == zenoh.SampleKind.PUT else "leave", node)

    def _event(self, event: str, node: str) -> None:
        if self._stopped:  # membership no longer matters, and callbacks could not write
            return
        with self._lock:
            if event == "join":
                if node in self._nodes:
                    return
                self._nodes.add(node)
            else:
                if node not in self._nodes:
                    return
                self._nodes.discard(node)
            callbacks = list(self._callbacks)
        for cb in callbacks:
            try:
                cb(event, node)
            except Exception:
                if self._stopped:  # closed while the callback ran (it could not write)
                    log.debug("on_nodes callback ended by close", exc_info=True)
                else:
                    log.exception("on_nodes callback failed")

    def stop(self) -> None:
        """Stop following membership: no more events or callbacks (the node is closing)."""
        self._stopped = True
        undeclare(self._sub, "membership subscriber")

    def close(self) -> None:
        """Give up this node's own token (others see it leave)."""
        if self._token is not None:
            undeclare(self._token, "node token")
            self._token = None
