"""Channel classes and their Zenoh QoS (paper §2.3: bandwidth assigned to give vital data priority).

=========  ================  ===========  ==========  =======  =====================================
channel    priority          reliability  congestion  express  cache / recovery
=========  ================  ===========  ==========  =======  =====================================
CONTROL    INTERACTIVE_HIGH  reliable     BLOCK       no       64 samples, heartbeat gap recovery
TELEMETRY  DATA_HIGH         reliable     DROP        no       last sample, heartbeat last-sample
BULK       DATA_LOW          best effort  DROP        no       last sample (late joiners only)
=========  ================  ===========  ==========  =======  =====================================

CONTROL (alarms, events, tasks, measures, fire-sensor readings) is never dropped: a congested
link makes the writer wait. TELEMETRY (poses, clock, grid) is keep-latest: a sample lost to
congestion is superseded by the next one, and the heartbeat lets a reader recover the last one.
BULK (images) is droppable, freshest wins, and yields the link to the other classes.

``express`` (no batching) is off for every class: measured here it cuts small-record
throughput more than tenfold (35k vs 450k msg/s), while an idle link already sends a lone
record at once; priority alone puts vital data first when links are busy.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import zenoh


class Channel(enum.IntEnum):
    """Traffic class of a slot; the value is what travels in the envelope's ``c`` field."""

    CONTROL = 0
    TELEMETRY = 1
    BULK = 2


@dataclass(frozen=True)
class QoS:
    priority: zenoh.Priority
    reliability: zenoh.Reliability
    congestion: zenoh.CongestionControl
    express: bool
    cache_samples: int
    heartbeat: float | None  # sporadic heartbeat period (s) for miss detection, None = off
    watch_queue: int  # default bound of a watcher's queue for this class


QOS: dict[Channel, QoS] = {
    Channel.CONTROL: QoS(
        zenoh.Priority.INTERACTIVE_HIGH,
        zenoh.Reliability.RELIABLE,
        zenoh.CongestionControl.BLOCK,
        False,
        64,
        0.5,
        4096,
    ),
    Channel.TELEMETRY: QoS(
        zenoh.Priority.DATA_HIGH,
        zenoh.Reliability.RELIABLE,
        zenoh.CongestionControl.DROP,
        False,
        1,
        1.0,
        256,
    ),
    Channel.BULK: QoS(
        zenoh.Priority.DATA_LOW,
        zenoh.Reliability.BEST_EFFORT,
        zenoh.CongestionControl.DROP,
        False,
        1,
        None,
        8,
    ),
}
