"""The record of a slot as a replica holds it (no Zenoh import here)."""

from __future__ import annotations

import time
from typing import Any, NamedTuple

from blackboard.channel import Channel


class Record(NamedTuple):
    """One slot value as held in a replica.

    ``timestamp`` is the writer's HLC time of the write (seconds since the Unix epoch); ``age``
    is how old that is by the local clock. (A named tuple: cheap to build on the receive path.)
    """

    key: str
    value: Any
    writer: str
    seq: int
    timestamp: float
    channel: Channel
    incarnation: int
    born: float

    @property
    def age(self) -> float:
        return time.time() - self.timestamp
