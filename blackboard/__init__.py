"""A general distributed blackboard (BBCS-style shared memory) on Eclipse Zenoh.

It knows nothing of fires: slots, replicas, codec, QoS channel classes and liveliness only::

    from blackboard import Blackboard, Channel, Record
    with Blackboard.open(mission="lousa", node="dacle", connect=("tcp/127.0.0.1:7447",)) as bb:
        seq = bb.write("dacle/alarms/3", {"p": 0.5}, channel=Channel.CONTROL)
        rec = bb.read("uav/heliv/pose")

The application's seams are typed with :class:`Board`; :class:`Channel`, :class:`Record`,
:class:`Board`, the errors and :class:`MemoryBoard` (for pure unit tests) import without Zenoh.
Every name is loaded on first use (``lazy_loader``, the package-facade style of the project);
only ``Blackboard``, ``Mesh``, ``open_router`` and ``QOS`` import Zenoh. See docs/blackboard.md
for the record envelope, key space and QoS mapping.
"""

import lazy_loader as lazy

__getattr__, __dir__, __all__ = lazy.attach(
    __name__,
    submod_attrs={
        "board": ["Board", "WatchHandle"],
        "channel": ["CHANNEL_COUNT", "Channel"],
        "core": ["Blackboard"],  # imports zenoh
        "errors": ["BlackboardError", "RecordError", "SecondWriterError"],
        "memory": ["MemoryBoard", "MemoryBus"],
        "mesh": ["Mesh", "open_router"],  # imports zenoh
        "qos": ["QOS"],  # imports zenoh
        "record": ["Record"],
        "values": ["Limits"],
        "watches": ["Watch"],
        "writer": ["NO_BATCHING", "Batching"],
    },
)
