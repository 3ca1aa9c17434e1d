"""What a node answers: the current values of the slots it writes, and its counters.

Each node declares a queryable on ``comets/<mission>/**`` that replies with the last record of
each of its slots matching the query (``Blackboard.query`` and ``comets bb get`` ask it), or
with the kept records of a CONTROL slot to a history query (:mod:`blackboard.repair`); and
one on ``@bb/stats/<node>`` that replies with its ``stats()`` as a msgpack map.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from typing import Any

import msgpack
import zenoh

from blackboard.channel import Channel
from blackboard.keys import stats_key
from blackboard.lifecycle import undeclare
from blackboard.repair import CONTROL_OF, parse_history
from blackboard.writer import Slot, Writer

log = logging.getLogger("blackboard")


class Server:
    """The queryables of one node."""

    def __init__(
        self,
        session: zenoh.Session,
        prefix: str,
        node: str,
        slots: Mapping[str, Slot],
        writer: Writer,
        stats: Callable[[], dict[str, Any]],
    ) -> None:
        self.node = node
        self._slots = slots
        self._writer = writer
        self._stats = stats
        self._values = session.declare_queryable(f"{prefix}**", self._on_query, complete=False)
        self._stats_q = session.declare_queryable(stats_key(prefix, node), self._on_stats_query)

    def _on_query(self, query: zenoh.Query) -> None:
        try:
            ke = query.key_expr
            params = query.parameters
            wanted = parse_history(params)  # a reader repairing a gap
            control_of = params.get(CONTROL_OF)  # a reader catching up after this node rejoined
            if control_of is not None and control_of != self.node:
                return
            for slot in list(self._slots.values()):
                if control_of is not None and slot.channel is not Channel.CONTROL:
                    continue
                if ke.intersects(zenoh.KeyExpr(slot.full)):
                    if wanted is None:
                        current = self._writer.current(slot)
                        samples = [current] if current is not None else []
                    else:
                        samples = self._writer.history(slot, *wanted)
                    for payload, attachment in samples:
                        query.reply(slot.full, payload, attachment=attachment)
        except Exception:  # a query must never take the node down: say what failed
            log.exception("blackboard %s: query failed", self.node)

    def _on_stats_query(self, query: zenoh.Query) -> None:
        try:
            query.reply(query.key_expr, msgpack.packb(self._stats(), use_bin_type=True))
        except Exception:  # as above
            log.exception("blackboard %s: stats query failed", self.node)

    def close(self) -> None:
        undeclare(self._values, "queryable")
        undeclare(self._stats_q, "stats queryable")
