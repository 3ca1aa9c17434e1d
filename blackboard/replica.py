"""The replica: the record a node holds of each slot, and the one rule that orders records.

:func:`order` is the consistency rule of docs/blackboard.md, written once. The replica applies
it to decide what it holds (and what it refuses as a replay); each watch applies it again to
its own view, to deliver every new record once and count what it missed (see
:mod:`blackboard.watches`). No Zenoh here.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence

from blackboard.record import Record

#: verdicts of :func:`order` on a record against the one held
NEW = 0  # no record held, or one of another writer: ownership decides, not order
ADVANCE = 1  # same incarnation, a larger seq
RESTART = 2  # a new incarnation of the writer, born later: its order starts afresh
DUPLICATE = 3  # same incarnation, the seq held
OUT_OF_ORDER = 4  # same incarnation, an older seq
REPLAY = 5  # an incarnation born no later than the one held


def order(prev: Record | None, writer: str, incarnation: int, born: float, seq: int) -> int:
    """Where a record of ``(writer, incarnation, born, seq)`` stands against ``prev``.

    Within one writer incarnation a record is new only if its ``seq`` is larger, so a late,
    duplicated or reordered record never moves a slot back in time. A different incarnation
    with a later ``born`` is a restart; one born earlier (or at the same time) is a replay.

    Examples
    --------
    >>> from blackboard.channel import Channel
    >>> held = Record("k", 1, "w", 5, 1.0, Channel.CONTROL, 7, 100.0)
    >>> order(held, "w", 7, 100.0, 6) == ADVANCE, order(held, "w", 7, 100.0, 5) == DUPLICATE
    (True, True)
    >>> order(held, "w", 8, 101.0, 1) == RESTART, order(held, "w", 6, 99.0, 9) == REPLAY
    (True, True)
    """
    if prev is None or prev.writer != writer:
        return NEW
    if prev.incarnation == incarnation:
        if seq > prev.seq:
            return ADVANCE
        return DUPLICATE if seq == prev.seq else OUT_OF_ORDER
    return RESTART if born > prev.born else REPLAY


class Replica:
    """The records of the slots a node replicates (and writes), and each slot's owner.

    A slot is owned by the first writer seen on it (or by this node once it claims it); a
    record of another writer is applied only if ``may_take_over(key, owner, writer)`` says so
    (see :mod:`blackboard.ownership`). ``records`` is read without the lock (a dict look-up is
    atomic); this node's writer stores its own records there directly.
    """

    def __init__(
        self,
        may_take_over: Callable[[str, str, str], bool],
        alive: Callable[[str], bool] = lambda node: True,
        max_slots: int = 1 << 16,
    ) -> None:
        self.records: dict[str, Record] = {}
        self._alive = alive
        self.max_slots = max_slots
        self._owner: dict[str, str] = {}
        self._may_take_over = may_take_over
        #: deleted slots: their deletion, so that an older record cannot bring one back
        self.tombstones: dict[str, Record] = {}
        self.lock = threading.Lock()
        self.restarts = 0
        self.takeovers = 0

    def own(self, key: str, node: str) -> None:
        """``node`` (this one) has claimed ``key``."""
        with self.lock:
            self._owner[key] = node

    def apply(self, key: str, recs: Sequence[Record]) -> tuple[str, str] | None:
        """Apply the records of one sample (one writer incarnation, increasing seq).

        Returns ``None`` when they are accepted (the newest is held unless an equal or newer
        one already is), or the ``(reason, detail)`` of their rejection.
        """
        newest = recs[-1]
        writer = newest.writer
        with self.lock:
            owner = self._owner.get(key)
            if owner != writer:
                if owner is None:
                    if len(self._owner) >= self.max_slots and not self._alive(writer):
                        return (
                            "too_many_slots",
                            f"{len(self._owner)} slots held; {writer!r} is not a live node",
                        )
                    self._owner[key] = writer
                elif self._may_take_over(key, owner, writer):
                    self._owner[key] = writer
                    self.takeovers += 1
                else:
                    return (
                        "second_writer",
                        f"slot {key!r} is owned by {owner!r}; records from {writer!r} refused",
                    )
            prev = self.records.get(key)
            if prev is None and self.tombstones:
                prev = self.tombstones.get(key)
            verdict = order(prev, writer, newest.incarnation, newest.born, newest.seq)
            if verdict <= RESTART:
                self.records[key] = newest
                if self.tombstones:
                    self.tombstones.pop(key, None)
                if verdict == RESTART:
                    self.restarts += 1
            elif verdict == REPLAY:
                return (
                    "replay",
                    f"record of an older incarnation of {writer!r} (seq {newest.seq})",
                )
        return None

    def delete(self, key: str, deletion: Record) -> tuple[str, str] | None:
        """Apply the deletion of slot ``key`` by ``deletion.writer`` (its seq orders it like a
        record). Only the slot's owner may delete it; ``None`` when applied or moot."""
        writer = deletion.writer
        with self.lock:
            owner = self._owner.get(key)
            if owner is None:
                return None  # a slot this node never held: nothing to delete
            if owner != writer:
                return (
                    "delete",
                    f"slot {key!r} is written by {owner!r}; {writer!r} may not delete it",
                )
            prev = self.records.get(key) or self.tombstones.get(key)
            verdict = order(prev, writer, deletion.incarnation, deletion.born, deletion.seq)
            if verdict == REPLAY:
                return ("replay", f"deletion by an older incarnation of {writer!r}")
            if verdict <= RESTART:
                self.records.pop(key, None)
                self.tombstones[key] = deletion
        return None

    def stale(self, now: float, forget_after: float) -> list[str]:
        """Slots whose writer is not alive and that were not written for ``forget_after`` s."""
        with self.lock:
            held = list(self.records.items()) + list(self.tombstones.items())
        alive = self._alive
        return [k for k, r in held if now - r.timestamp > forget_after and not alive(r.writer)]

    def forget(self, keys: list[str]) -> None:
        """Forget everything held of ``keys`` (records, deletions, owners)."""
        with self.lock:
            for key in keys:
                self.records.pop(key, None)
                self.tombstones.pop(key, None)
                self._owner.pop(key, None)

    def matching(self, includes: Callable[[str], bool]) -> list[Record]:
        """The records held of the slots whose key satisfies ``includes``."""
        with self.lock:
            return [rec for key, rec in self.records.items() if includes(key)]

    def __len__(self) -> int:
        return len(self.records)
