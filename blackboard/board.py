"""The typed face of a blackboard, for the application's seams (no Zenoh import here).

Nodes, the lockstep and the recorder need a handful of operations; they are typed with
:class:`Board` instead of the concrete :class:`blackboard.Blackboard`, so that a pure unit test
can hand them a :class:`blackboard.memory.MemoryBoard` instead, and so that importing the type
(and :class:`~blackboard.channel.Channel`, :class:`~blackboard.record.Record`) never imports
Zenoh.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import Any, Protocol, runtime_checkable

from blackboard.channel import Channel
from blackboard.record import Record


@runtime_checkable
class WatchHandle(Protocol):
    """What :meth:`Board.watch` returns: closable (after a ``drain`` of what had arrived, when
    asked); an iterator when made without callback."""

    keyexpr: str

    def close(self) -> None: ...

    def drain(self, timeout: float) -> bool: ...

    def get(self, timeout: float | None = None) -> Record | None: ...

    def __iter__(self) -> Iterator[Record]: ...


@runtime_checkable
class Board(Protocol):
    """One node's view of the mission blackboard (see :class:`blackboard.Blackboard`)."""

    node: str
    mission: str
    incarnation: int  # of this run of the node: in each record it writes

    def write(self, key: str, value: Any, channel: Channel = Channel.CONTROL) -> int:
        """Publish ``value`` to slot ``key``; its sequence number."""
        ...

    def write_many(
        self, key: str, values: Sequence[Any], channel: Channel = Channel.CONTROL
    ) -> list[int]:
        """Publish ``values`` to slot ``key`` in order, as one burst (one sample where the
        transport batches); their sequence numbers."""
        ...

    def claim(self, key: str, channel: Channel = Channel.CONTROL) -> None:
        """Take slot ``key`` on ``channel`` before its first record (readers see the writer
        before anything is sent: nothing is lost while they find it)."""
        ...

    def delete(self, key: str) -> int:
        """Delete slot ``key`` (this node writes it); the deletion's seq."""
        ...

    def read(self, key: str) -> Record | None:
        """The replica's current record of slot ``key``, or ``None``; never blocks."""
        ...

    def watch(
        self,
        keyexpr: str,
        callback: Callable[[Record], Any] | None = None,
        *,
        maxsize: int | None = None,
    ) -> WatchHandle:
        """Deliver new records of slots matching ``keyexpr`` (to ``callback``, or iterate)."""
        ...

    def replicate(self, keyexpr: str) -> WatchHandle:
        """Keep a replica of the slots matching ``keyexpr`` without a callback."""
        ...

    def query(self, keyexpr: str, timeout: float = 2.0) -> list[Record]:
        """The current values of slots matching ``keyexpr``, sorted by key."""
        ...

    def nodes(self) -> set[str]:
        """Names of the live nodes of the mission."""
        ...

    def on_nodes(self, callback: Callable[[str, str], Any]) -> None:
        """Call ``callback(event, node)`` with ``"join"``/``"leave"``."""
        ...

    def register_validator(self, keyexpr: str, fn: Callable[[Any], Any]) -> None:
        """Also check values of slots matching ``keyexpr`` with ``fn(value)`` (raises)."""
        ...

    def stats(self) -> dict[str, Any]:
        """Counters (sent, received, rejected per reason, ...)."""
        ...

    def close(self) -> None:
        """Leave the mission (idempotent)."""
        ...
