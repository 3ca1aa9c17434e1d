"""Heads: a node tells, after each burst of CONTROL writes, the last seq of those slots.

A CONTROL record whose sample is lost is repaired when a later record of its slot shows the
gap (:class:`blackboard.repair.Repairer`), or when its writer is seen to leave and rejoin
(:class:`blackboard.repair.Resync`). The last record of a burst has neither if the link stayed
up for the writer's liveliness (a held outage shorter than the lease, a loss Zenoh's own
recovery did not see): nothing comes after it, and the writer never left.

So each node's :class:`HeadsAnnouncer` watches its own CONTROL slots and, once a slot has been
quiet for :data:`ANNOUNCE_AFTER_S` (twice, in case the first is lost too), publishes the slot's
last seq on ``@bb/heads/<node>``: one small message per burst end, none while a slot is written
steadily (each record then shows the gap before it). A reader's :class:`HeadsListener` checks the
sender's identity, finds the repairing watches that are behind such a head
(:meth:`blackboard.watches.Watch.behind`), and has :class:`~blackboard.repair.Resync` fetch the
slot's current record from its writer, repairing the gap before it. A forged head costs one query
at most: what the query brings back takes the receive path of every record.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import msgpack
import zenoh

from blackboard.channel import Channel
from blackboard.keys import INFRA
from blackboard.lifecycle import undeclare
from blackboard.writer import Slot

log = logging.getLogger("blackboard")

#: quiet times (s) after a CONTROL slot's last write at which its head is announced
ANNOUNCE_AFTER_S = (1.0, 3.0)
#: how often (s) the announcer looks at the node's slots
POLL_S = 0.25
#: most slots one heads message names (a node writing more announces the rest next poll)
MAX_HEADS = 256


def heads_key(prefix: str, node: str) -> str:
    """The key on which ``node`` announces its heads."""
    return f"{prefix}{INFRA}/heads/{node}"


def encode_heads(node: str, incarnation: int, born: float, heads: list[tuple[str, int]]) -> bytes:
    """A heads message: ``[node, incarnation, born, [[key, seq], ...]]`` in msgpack.

    Examples
    --------
    >>> decode_heads(encode_heads("dacle", 7, 100.0, [("dacle/events", 12)]))
    ('dacle', 7, 100.0, [('dacle/events', 12)])
    """
    return msgpack.packb([node, incarnation, born, [list(h) for h in heads]])


def decode_heads(data: bytes) -> tuple[str, int, float, list[tuple[str, int]]] | None:
    """The fields of a heads message, or ``None`` if it is not one (any malformed input).

    Examples
    --------
    >>> decode_heads(b"junk") is None, decode_heads(msgpack.packb(["n", 1, 2.0, [["k", -1]]]))
    (True, None)
    """
    try:
        node, inc, born, heads = msgpack.unpackb(data, strict_map_key=True)
        if not (isinstance(node, str) and isinstance(inc, int) and isinstance(born, float)):
            return None
        out = []
        for key, seq in heads[:MAX_HEADS]:
            if not isinstance(key, str) or not isinstance(seq, int) or seq < 1:
                return None
            out.append((key, seq))
        return node, inc, born, out
    except Exception:  # noqa: BLE001 - whatever the bytes are, they are no heads message
        return None


class HeadsAnnouncer:
    """Publishes the heads of one node's CONTROL slots after each burst (a thread).

    Parameters
    ----------
    session : the node's Zenoh session.
    prefix : the mission prefix.
    node, incarnation, born : who writes (as in every record of the node).
    slots : the node's slots (read, never changed).
    """

    def __init__(
        self,
        session: zenoh.Session,
        prefix: str,
        node: str,
        incarnation: int,
        born: float,
        slots: Mapping[str, Slot],
    ) -> None:
        self._node, self._inc, self._born = node, incarnation, born
        self._slots = slots
        self._new_timestamp = session.new_timestamp  # readers check who sent it by its id
        # heads share the CONTROL priority, so that they travel behind the records they name
        self._pub = session.declare_publisher(
            heads_key(prefix, node),
            priority=zenoh.Priority.INTERACTIVE_HIGH,
            congestion_control=zenoh.CongestionControl.DROP,
            reliability=zenoh.Reliability.RELIABLE,
        )
        self._seen: dict[str, list[Any]] = {}  # key: [last seq, when it changed, announcements]
        self._stop = threading.Event()
        self.announced = 0  # heads messages sent
        self._thread = threading.Thread(target=self._run, name="bb-heads", daemon=True)
        self._thread.start()

    def due(self, now: float) -> list[tuple[str, int]]:
        """The ``(key, seq)`` heads to announce at ``now`` (``time.monotonic()``)."""
        out = []
        for slot in list(self._slots.values()):
            history = slot.history  # CONTROL slots only; the records the node has sent
            if not history or slot.channel is not Channel.CONTROL:
                continue
            seq = history[-1].seq
            seen = self._seen.get(slot.key)
            if seen is None or seen[0] != seq:
                self._seen[slot.key] = [seq, now, 0]
                continue
            quiet, told = now - seen[1], seen[2]
            if told < len(ANNOUNCE_AFTER_S) and quiet >= ANNOUNCE_AFTER_S[told]:
                while told < len(ANNOUNCE_AFTER_S) and quiet >= ANNOUNCE_AFTER_S[told]:
                    told += 1
                seen[2] = told
                out.append((slot.key, seq))
                if len(out) >= MAX_HEADS:
                    break
        return out

    def _run(self) -> None:
        while not self._stop.wait(POLL_S):
            try:
                heads = self.due(time.monotonic())
                if heads:
                    msg = encode_heads(self._node, self._inc, self._born, heads)
                    self._pub.put(msg, timestamp=self._new_timestamp())
                    self.announced += 1
            except Exception as exc:  # noqa: BLE001 - the session is closing, or closed
                if not self._stop.is_set():
                    log.debug("blackboard %s: heads not sent: %s", self._node, exc)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        undeclare(self._pub, "heads publisher")


class HeadsListener:
    """Finds the repairing watches that are behind another node's heads.

    Parameters
    ----------
    session : the node's Zenoh session.
    prefix, node : the mission prefix and this node's name (its own heads are ignored).
    identify : the identity check of records (:meth:`blackboard.identity.Identities.check`).
    watches : the node's repairing watches, at the time of the call.
    catch_up : called with the writer and the ``[(watch, key)]`` pairs that are behind it.
    reject : counts a refused heads message (``reason, detail, writer, key``).
    """

    def __init__(
        self,
        session: zenoh.Session,
        prefix: str,
        node: str,
        identify: Callable[[str, int, object | None], str | None],
        watches: Callable[[], Iterable[Any]],
        catch_up: Callable[[str, list[tuple[Any, str]]], None],
        reject: Callable[[str, str, str, str], None],
    ) -> None:
        self._node = node
        self._identify = identify
        self._watches = watches
        self._catch_up = catch_up
        self._reject = reject
        self._sub = session.declare_subscriber(heads_key(prefix, "*"), self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        try:
            self.on_heads(sample.payload.to_bytes(), sample.timestamp)
        except Exception:  # noqa: BLE001 - Zenoh's thread must go on
            log.exception("blackboard %s: heads message failed", self._node)

    def on_heads(self, data: bytes, stamp: Any) -> None:
        """Handle one heads message (``stamp``: its sample's timestamp, for the identity)."""
        msg = decode_heads(data)
        if msg is None:
            self._reject("malformed", "a heads message that is not one", "unknown writer", "")
            return
        writer, inc, born, heads = msg
        if writer == self._node:
            return
        why = self._identify(writer, inc, None if stamp is None else stamp.get_id())
        if why is not None:
            self._reject("impersonation", why, writer, f"{INFRA}/heads/{writer}")
            return
        watches = list(self._watches())
        behind = [
            (w, key) for key, seq in heads for w in watches if w.behind(key, writer, inc, born, seq)
        ]
        if behind:
            self._catch_up(writer, behind)

    def close(self) -> None:
        undeclare(self._sub, "heads subscriber")
