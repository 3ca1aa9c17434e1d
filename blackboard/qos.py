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

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import zenoh
import zenoh.ext as zext

from blackboard.channel import Channel

__all__ = ["QOS", "Channel", "QoS", "declare_publisher", "declare_watch_subscriber"]

log = logging.getLogger("blackboard")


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


def declare_publisher(
    session: zenoh.Session, full_key: str, channel: Channel, *, lossless: bool = False
) -> Any:
    """The AdvancedPublisher of a slot on ``channel``: its QoS, cache and miss detection.

    ``lossless`` makes every class reliable, and a full queue block the writer instead of
    dropping the sample: a lockstep simulation, where a frame or pose dropped on a busy machine
    would change the seeded run, and the steps pace the writers anyway. Zenoh carries both in
    each message, so the routers on the way block too. Blocking alone is not enough: measured
    here, 600 best-effort 60 kB samples written at once through a router arrived 72 times in
    600 with BLOCK, and all 600 once reliable.
    """
    qos = QOS[channel]
    congestion = zenoh.CongestionControl.BLOCK if lossless else qos.congestion
    reliability = zenoh.Reliability.RELIABLE if lossless else qos.reliability
    miss = (
        zext.MissDetectionConfig(heartbeat=None, sporadic_heartbeat=qos.heartbeat)
        if qos.heartbeat
        else None
    )
    return zext.declare_advanced_publisher(
        session,
        full_key,
        congestion_control=congestion,
        priority=qos.priority,
        express=qos.express,
        reliability=reliability,
        cache=zext.CacheConfig(max_samples=qos.cache_samples),
        sample_miss_detection=miss,
        publisher_detection=True,
    )


def declare_watch_subscriber(
    session: zenoh.Session, full_keyexpr: str, ring: int, on_miss: Callable[[Any], Any]
) -> tuple[Callable[[], Any], list[Any]]:
    """The AdvancedSubscriber of a watch: a drop-oldest ring of ``ring`` samples, the current
    value of every matching slot first (late joiners), heartbeat-driven gap recovery, and
    ``on_miss`` told of samples lost for good. Returns the ring's ``recv`` and the entities
    to undeclare on close.

    History asks a late-detected publisher for as many samples as the control cache holds: a
    reader whose link was cut (a partition, a router restart) is a "late joiner" again and gets
    back every control record it missed; the watch drops those it had by sequence number, and
    the other classes cache only their last sample anyway."""
    sub = zext.declare_advanced_subscriber(
        session,
        full_keyexpr,
        zenoh.handlers.RingChannel(ring),
        history=zext.HistoryConfig(
            detect_late_publishers=True, max_samples=QOS[Channel.CONTROL].cache_samples
        ),
        recovery=zext.RecoveryConfig(periodic_queries=None, heartbeat=True),
    )
    entities = [sub]
    try:
        entities.insert(0, sub.sample_miss_listener(on_miss))
    except Exception as exc:  # the miss listener is an extra, never fatal
        log.debug("no sample miss listener: %s", exc)
    return sub.handler.recv, entities
