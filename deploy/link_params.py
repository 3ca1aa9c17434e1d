"""A link's parameters and counters (:mod:`deploy.linkproxy` applies them).

Examples
--------
>>> LinkParams(rate_bps=64_000, delay_s=0.2).scaled(4.0)
LinkParams(rate_bps=256000.0, delay_s=0.05, jitter_s=0.0, burst_bytes=None, outage_mode='hold')
>>> parse_endpoint("tcp/127.0.0.1:7447")
('127.0.0.1', 7447)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

#: Bytes read from a socket at a time (also the token bucket's largest take).
CHUNK = 2048
#: Kernel socket buffer asked for on both sides of the proxy (Linux doubles it).
SOCKET_BUFFER = 2048
#: Bytes in flight per direction when the bandwidth-delay product is smaller than this.
MIN_INFLIGHT = 2048
#: Bytes in flight per direction at most (an unlimited rate with a long delay).
MAX_INFLIGHT = 1 << 20
OUTAGE_MODES = ("hold", "reset")


@dataclass(frozen=True)
class LinkParams:
    """How one link behaves (each direction alike).

    Parameters
    ----------
    rate_bps
        bits per second, or None for unlimited.
    delay_s
        one-way delay (s).
    jitter_s
        extra delay, uniform in [0, jitter_s] (s); it never reorders.
    burst_bytes
        token bucket depth (bytes); default: 50 ms of the rate, at least 1 KiB and at
        most 16 KiB.
    outage_mode
        what an outage does to the connections: ``"hold"`` or ``"reset"``.
    """

    rate_bps: float | None = None
    delay_s: float = 0.0
    jitter_s: float = 0.0
    burst_bytes: int | None = None
    outage_mode: str = "hold"

    def __post_init__(self) -> None:
        if self.rate_bps is not None and not (self.rate_bps > 0 and math.isfinite(self.rate_bps)):
            raise ValueError(f"rate_bps must be a positive number or None, got {self.rate_bps!r}")
        for name in ("delay_s", "jitter_s"):
            v = getattr(self, name)
            if not (v >= 0 and math.isfinite(v)):
                raise ValueError(f"{name} must be a number >= 0, got {v!r}")
        if self.burst_bytes is not None and not self.burst_bytes >= 1:
            raise ValueError(f"burst_bytes must be >= 1, got {self.burst_bytes!r}")
        if self.outage_mode not in OUTAGE_MODES:
            raise ValueError(f"outage_mode must be hold or reset, got {self.outage_mode!r}")

    @property
    def depth(self) -> int:
        """The token bucket's depth in bytes."""
        if self.burst_bytes is not None:
            return int(self.burst_bytes)
        if self.rate_bps is None:
            return CHUNK
        return int(max(1024, min(16384, self.rate_bps / 8 * 0.05)))

    def scaled(self, speed: float) -> LinkParams:
        """The same link seen in a run at ``speed`` × real time: rates × speed, delays ÷ speed
        (docs/deploy.md, "Links"). The bucket depth keeps its duration, so it scales too."""
        if not speed > 0:
            raise ValueError(f"speed must be positive, got {speed!r}")
        return replace(
            self,
            rate_bps=None if self.rate_bps is None else self.rate_bps * speed,
            delay_s=self.delay_s / speed,
            jitter_s=self.jitter_s / speed,
            burst_bytes=None if self.burst_bytes is None else max(1, int(self.burst_bytes)),
        )

    def inflight_cap(self) -> int:
        """Bytes one direction may hold serialized but not yet delivered."""
        if self.rate_bps is None:
            return MAX_INFLIGHT if self.delay_s + self.jitter_s > 0 else MIN_INFLIGHT
        bdp = self.rate_bps / 8 * (self.delay_s + self.jitter_s)
        return int(min(MAX_INFLIGHT, max(MIN_INFLIGHT, 1.25 * bdp + self.depth)))


@dataclass(frozen=True)
class RandomOutages:
    """Random outages: up and down times drawn from exponentials with these means (s)."""

    mean_up_s: float
    mean_down_s: float
    seed: int = 0

    def __post_init__(self) -> None:
        if not (self.mean_up_s > 0 and self.mean_down_s > 0):
            raise ValueError("mean up and down times must be positive")


@dataclass
class DirectionStats:
    bytes: int = 0
    chunks: int = 0
    max_inflight: int = 0


@dataclass
class ProxyStats:
    """What a proxy has done (``LinkProxy.stats()`` returns it as a dict)."""

    up: DirectionStats = field(default_factory=DirectionStats)  # client → upstream
    down: DirectionStats = field(default_factory=DirectionStats)  # upstream → client
    connections: int = 0
    refused: int = 0
    resets: int = 0
    outages: int = 0
    outage_s: float = 0.0


def parse_endpoint(endpoint: str) -> tuple[str, int]:
    """``tcp/host:port``, ``tls/host:port`` or ``host:port`` → ``(host, port)``."""
    text = endpoint.split("/", 1)[1] if endpoint.startswith(("tcp/", "tls/")) else endpoint
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise ValueError(f"not a tcp endpoint host:port: {endpoint!r}")
    return host, int(port)
