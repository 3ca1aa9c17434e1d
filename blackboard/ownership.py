"""Ownership: one writer per slot, by claim tokens and by the records themselves.

A writer claims a slot with the liveliness token ``@bb/claim/<node>/<t_ns>/<key>``. The first
write asks the network for live claims and raises :class:`SecondWriterError` if another node
holds one; two racing claims are settled by the earliest ``(t_ns, node)``, and the loser's
next writes raise. Readers also refuse records of a second writer on an owned slot while the
owner is alive, unless its claim is the earlier one (:meth:`Ownership.may_take_over`, used by
the replica).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import zenoh

from blackboard.errors import SecondWriterError
from blackboard.keys import claim_token, claims_of, parse_claim
from blackboard.lifecycle import undeclare
from blackboard.record import Record

log = logging.getLogger("blackboard")


class Ownership:
    """The claims a node knows of (its own and the network's) and the slots it lost."""

    def __init__(
        self,
        session: zenoh.Session,
        prefix: str,
        node: str,
        *,
        claim_timeout: float,
        max_future: float,
        alive: Callable[[str], bool],
        held: Callable[[str], Record | None],
    ) -> None:
        self._session = session
        self._prefix = prefix
        self.node = node
        self.claim_timeout = claim_timeout
        # an earlier claim wins only within a race: a claim older than the owner's by more than
        # this was not there when the owner asked (its time is implausible: a squatted token)
        self._race_ns = int((claim_timeout + max_future) * 1e9)
        self._future_ns = int(max_future * 1e9)
        self._alive = alive
        self._held = held
        self._claims: dict[str, dict[str, int]] = {}  # key -> {node: t_ns} of live tokens
        self._mine: dict[str, int] = {}  # key -> t_ns of this node's claims
        #: slots this node claimed but lost to an earlier claim (key -> winner)
        self.lost: dict[str, str] = {}
        self._lock = threading.Lock()
        self._sub = session.liveliness().declare_subscriber(
            claims_of(prefix), self._on_claim, history=True
        )

    def claim(self, key: str) -> Any:
        """Claim ``key`` for this node; its liveliness token. :class:`SecondWriterError` if
        another live node holds a claim on it or is the writer of the record held."""
        others: set[str] = set()
        try:
            replies = self._session.liveliness().get(
                claims_of(self._prefix, key), timeout=self.claim_timeout
            )
            for reply in replies:
                if reply.ok is None:
                    continue
                try:
                    node, t, _ = parse_claim(self._prefix, str(reply.ok.key_expr))
                except ValueError:  # not a claim token of ours
                    continue
                if node != self.node and self._counts(node, t):
                    others.add(node)
        except zenoh.ZError as exc:
            log.debug("claim query for %s failed: %s", key, exc)
        with self._lock:
            held_claims = dict(self._claims.get(key, {}))
        others.update(n for n, t in held_claims.items() if n != self.node and self._counts(n, t))
        held = self._held(key)
        if held is not None and held.writer != self.node and self._alive(held.writer):
            others.add(held.writer)
        if others:
            raise SecondWriterError(
                f"slot {key!r} is already written by node {sorted(others)[0]!r}; "
                f"node {self.node!r} may not write it"
            )
        t_ns = time.time_ns()
        self._mine[key] = t_ns
        return self._session.liveliness().declare_token(
            claim_token(self._prefix, self.node, t_ns, key)
        )

    def may_take_over(self, key: str, owner: str, writer: str) -> bool:
        """Whether records of ``writer`` may replace those of ``owner`` on ``key``."""
        if owner == self.node:
            return False
        if not self._alive(owner):
            return True  # the owner is gone: a new writer (or its restart) takes the slot
        claims = self._claims.get(key)
        if not claims:
            return False
        t_writer, t_owner = claims.get(writer), claims.get(owner)
        if t_writer is None or t_owner is None or not self._counts(writer, t_writer):
            return False
        return self._wins((t_writer, writer), (t_owner, owner))

    def _counts(self, node: str, t_ns: int) -> bool:
        """Whether a claim token counts: its node is alive and its time is not in the future."""
        return self._alive(node) and t_ns <= time.time_ns() + self._future_ns

    def _wins(self, claim: tuple[int, str], other: tuple[int, str]) -> bool:
        """Whether ``claim`` beats ``other`` in a race (earliest wins, within the race window)."""
        return claim < other and other[0] - claim[0] <= self._race_ns

    def _on_claim(self, sample: zenoh.Sample) -> None:
        try:
            node, t, key = parse_claim(self._prefix, str(sample.key_expr))
        except ValueError:
            return
        put = sample.kind == zenoh.SampleKind.PUT
        with self._lock:
            claims = self._claims.setdefault(key, {})
            if put:
                claims[node] = t
            else:
                claims.pop(node, None)
                if not claims:
                    self._claims.pop(key, None)
            mine = self._mine.get(key)
            lost = (
                put
                and mine is not None
                and node != self.node
                and self._counts(node, t)
                and self._wins((t, node), (mine, self.node))
            )
            if lost:
                self.lost[key] = node
        if lost:
            log.warning(
                "node %s: slot %r was claimed earlier by %s; further writes are refused",
                self.node,
                key,
                node,
            )

    def stop(self) -> None:
        """Stop following the network's claims (the node is closing)."""
        undeclare(self._sub, "claim subscriber")
