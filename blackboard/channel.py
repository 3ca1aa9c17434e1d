"""Channel classes of slots (their Zenoh QoS is in :mod:`blackboard.qos`); no Zenoh import here."""

from __future__ import annotations

import enum


class Channel(enum.IntEnum):
    """Traffic class of a slot; the value is what travels in the envelope's channel field."""

    CONTROL = 0
    TELEMETRY = 1
    BULK = 2


#: all channels, indexed by their wire value
CHANNELS: tuple[Channel, ...] = tuple(Channel)
#: how many channel classes there are (per-channel counters are lists of this length)
CHANNEL_COUNT = len(CHANNELS)
#: the largest channel value a record may carry
MAX_CHANNEL = CHANNEL_COUNT - 1
