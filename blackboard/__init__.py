"""A general distributed blackboard (BBCS-style shared memory) on Eclipse Zenoh.

It knows nothing of fires: slots, replicas, codec, QoS channel classes and liveliness only::

    from blackboard import Blackboard, Channel, Record
    with Blackboard.open(mission="lousa", node="dacle", connect=("tcp/127.0.0.1:7447",)) as bb:
        seq = bb.write("dacle/alarms/3", {"p": 0.5}, channel=Channel.CONTROL)
        rec = bb.read("uav/heliv/pose")

See docs/blackboard.md for the record envelope, key space and QoS mapping.
"""

from blackboard.codec import Limits, RecordError
from blackboard.core import Blackboard, BlackboardError, Record, SecondWriterError, Watch
from blackboard.mesh import Mesh, open_router
from blackboard.qos import QOS, Channel
from blackboard.writer import NO_BATCHING, Batching

__all__ = [
    "NO_BATCHING",
    "QOS",
    "Batching",
    "Blackboard",
    "BlackboardError",
    "Channel",
    "Limits",
    "Mesh",
    "Record",
    "RecordError",
    "SecondWriterError",
    "Watch",
    "open_router",
]
