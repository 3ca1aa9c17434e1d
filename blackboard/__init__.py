"""A general distributed blackboard (BBCS-style shared memory) on Eclipse Zenoh.

It knows nothing of fires: slots, replicas, codec, QoS channel classes and liveliness only::

    from blackboard import Blackboard, Channel, Record
    with Blackboard.open(mission="lousa", node="dacle", connect=("tcp/127.0.0.1:7447",)) as bb:
        seq = bb.write("dacle/alarms/3", {"p": 0.5}, channel=Channel.CONTROL)
        rec = bb.read("uav/heliv/pose")

The application's seams are typed with :class:`Board`; :class:`Channel`, :class:`Record`,
:class:`Board`, the errors and :class:`MemoryBoard` (for pure unit tests) import without Zenoh.
The Zenoh-backed names (``Blackboard``, ``Mesh``, ``open_router``, ``QOS``) are imported on
first use. See docs/blackboard.md for the record envelope, key space and QoS mapping.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from blackboard.board import Board, WatchHandle
from blackboard.channel import CHANNEL_COUNT, Channel
from blackboard.errors import BlackboardError, RecordError, SecondWriterError
from blackboard.memory import MemoryBoard, MemoryBus
from blackboard.record import Record
from blackboard.values import Limits
from blackboard.watches import Watch
from blackboard.writer import NO_BATCHING, Batching

if TYPE_CHECKING:
    from blackboard.core import Blackboard
    from blackboard.mesh import Mesh, open_router
    from blackboard.qos import QOS

#: names whose modules import Zenoh: loaded when first asked for
_LAZY = {
    "Blackboard": "blackboard.core",
    "Mesh": "blackboard.mesh",
    "open_router": "blackboard.mesh",
    "QOS": "blackboard.qos",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'blackboard' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


__all__ = [
    "CHANNEL_COUNT",
    "NO_BATCHING",
    "QOS",
    "Batching",
    "Blackboard",
    "BlackboardError",
    "Board",
    "Channel",
    "Limits",
    "MemoryBoard",
    "MemoryBus",
    "Mesh",
    "Record",
    "RecordError",
    "SecondWriterError",
    "Watch",
    "WatchHandle",
    "open_router",
]
