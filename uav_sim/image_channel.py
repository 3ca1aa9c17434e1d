"""The adaptive virtual image channel of one camera (paper §2.2): what to send, and when.

A UAV's camera stream to an AIIP on the ground adapts JPEG quality, region of interest,
resolution and frame rate to the goodput the link gives it, so that the freshest frame arrives
with a bounded delay. :class:`ImageChannel` is the decision, pure and without I/O: the vehicle
node tells it what it sent and what the AIIP acknowledged (``aiip/<uav>/<cam>/frame_ack``), on
the vehicle's own mission clock, and asks it whether a frame may go now and with how many
bytes (:mod:`uav_sim.frame_encoding` then picks the best rung of :meth:`ImageChannel.rungs`
that fits).

Measurement (mission seconds, so a ``--speed X`` run measures what the real link carries):

- **goodput** ``G``: bytes acknowledged per second of *busy* channel time over the last
  ``window`` frames (the time a frame of this camera was in flight, from its publication to its
  acknowledgement, counted once when frames overlap). Round trips count as busy, so on a link
  of long delay this reads low. One frame in ``size_probe_every`` is offered twice the budget
  (:meth:`ImageChannel.frame_budget`): with frames of different sizes in the window, busy time
  is fitted as ``latency + bytes / G``, and that ``G`` is taken, up to ``max_fit_gain`` times
  the plain estimate.
- **delay**: acknowledgement time minus publication time of each frame (how late the AIIP's
  freshest frame is, plus the acknowledgement's way back: an upper bound).

Decision, after each acknowledgement:

1. the per-frame budget ``B = min(u·G·P₀, G·D)`` (``u`` the share of the goodput frames may
   use, ``P₀`` the camera's own frame period, ``D`` the target transfer time of one frame);
2. the encoder takes the first rung that fits ``B``: the camera's JPEG quality stepped down to
   the floor (never lower), then the centre crop when the gimbal tracks a target (the region of
   interest), then lower resolutions;
3. when even the cheapest rung (floor quality, smallest scale) exceeds ``B``, the period grows
   to ``size / (u·G)``, up to ``max_period``; if that is not enough, or one such frame alone
   takes longer than the delay bound, the channel **cannot carry the floor** and says so;
4. while one frame of the cheapest rung would take longer than the delay bound, frames are
   **held**, not sent: such a frame arrives late and only fills the link. One probe frame every
   ``probe_period`` seconds re-measures the goodput, so the channel sees the link come back.

Hysteresis: a lower budget or a longer period is taken at once; a higher budget or a shorter
period only when it gains at least ``up_factor`` and ``hold`` seconds passed since the last
change. Queueing is bounded by construction: at most ``max_in_flight`` frames of a camera are
unacknowledged at a time (one by default). A frame unacknowledged for ``lost_after`` seconds
is given up (counted lost, and it bounds the goodput: ``n`` bytes not through in
``lost_after`` s); one more frame may then go, but not a second while the first may still be
on its way (``4·lost_after``). A frame older than an acknowledged one is lost.

Examples
--------
>>> ch = ImageChannel(ChannelConfig(quality=75, floor=40), period=0.5)
>>> ch.may_send(0.0)  # nothing measured yet: the camera's own settings
True
>>> ch.sent(0.0, 0.0, 9000, ch.rungs()[0])
>>> ch.may_send(0.5)  # one frame in flight: the next waits for its acknowledgement
False
>>> for k in range(1, 8):  # a slow link: each 9 kB frame takes 1.5 s to come back
...     ch.acked(1.5 * k - 1.5, 1.5 * k)
...     assert ch.may_send(1.5 * k)
...     ch.sent(1.5 * k, 1.5 * k, 9000, ch.rungs()[0])
>>> round(ch.goodput())  # bytes/s
6000
>>> round(ch.budget)  # bytes per frame: 80 % of 6 kB/s at the camera's 2 frames/s
2400
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

__all__ = ["ChannelConfig", "ImageChannel", "Rung"]


@dataclass(frozen=True)
class Rung:
    """One way to send a frame: JPEG ``quality``, ``scale`` of the (cropped) image, and
    ``crop``, the side fraction of the centred region of interest kept (1: the whole frame)."""

    quality: int
    scale: float = 1.0
    crop: float = 1.0


@dataclass(frozen=True)
class ChannelConfig:
    """Parameters of one camera's channel (times in mission seconds, sizes in bytes).

    Parameters
    ----------
    quality
        the camera's own JPEG quality: the best rung.
    floor
        the lowest JPEG quality sent: where the characterization shows P_D / P_F intact
        (:meth:`aiip.detector.FireDetector.quality_floor`).
    quality_step
        quality decrement between rungs.
    scales
        resolutions tried at the floor, descending, the first 1.
    roi
        side fraction of the centred crop used when the gimbal tracks a target (1: never).
    delay_target
        target transfer time of one frame (s).
    delay_bound
        a frame of the cheapest rung taking longer than this means the floor cannot be carried.
    utilisation
        share of the measured goodput the frames may take (the rest: control records).
    max_period_factor
        slowest frame period, as a multiple of the camera's own.
    max_in_flight
        unacknowledged frames allowed at a time (bounds the queueing).
    lost_after
        an unacknowledged frame is given up after this (s).
    hold
        seconds at a setting before a step up.
    up_factor
        a step up must gain at least this factor.
    window
        frames in the goodput and delay estimates.
    probe_period
        while even the floor cannot arrive within ``delay_bound``, one frame every this many
        seconds (the others are held).
    size_probe_every
        one frame in this many is offered ``size_probe_factor`` times the budget (a *size
        probe*): frames of different sizes let the goodput estimate separate the link's rate
        from its round trip (0: never).
    size_probe_factor
        the size probe's budget, as a multiple of the budget.
    max_fit_gain
        the latency-corrected goodput is believed up to this multiple of the plain one.
    """

    quality: int = 75
    floor: int = 40
    quality_step: int = 5
    scales: tuple[float, ...] = (1.0, 0.75, 0.5)
    roi: float = 0.6
    delay_target: float = 0.8
    delay_bound: float = 2.0
    utilisation: float = 0.8
    max_period_factor: float = 4.0
    max_in_flight: int = 1
    lost_after: float = 4.0
    hold: float = 5.0
    up_factor: float = 1.25
    window: int = 8
    probe_period: float = 10.0
    size_probe_every: int = 4
    size_probe_factor: float = 2.0
    max_fit_gain: float = 2.0

    def __post_init__(self) -> None:
        if not 1 <= self.floor <= self.quality <= 100:
            raise ValueError(
                f"expected 1 <= floor <= quality <= 100, got {self.floor}, {self.quality}"
            )
        if self.quality_step < 1:
            raise ValueError("quality_step: expected >= 1")
        s = np.asarray(self.scales, np.float64)
        if s.size == 0 or s[0] != 1.0 or np.any(np.diff(s) >= 0) or s[-1] <= 0:
            raise ValueError("scales: expected 1.0 first, then decreasing positive values")
        if not 0 < self.roi <= 1:
            raise ValueError("roi: expected (0, 1]")
        positive = (
            "delay_target",
            "delay_bound",
            "utilisation",
            "lost_after",
            "up_factor",
            "probe_period",
        )
        for name in positive:
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: expected a positive number, got {v!r}")
        if self.utilisation > 1 or self.up_factor < 1 or self.max_period_factor < 1:
            raise ValueError("expected utilisation <= 1, up_factor >= 1, max_period_factor >= 1")
        if self.max_in_flight < 1 or self.window < 2 or self.hold < 0:
            raise ValueError("expected max_in_flight >= 1, window >= 2, hold >= 0")


class ImageChannel:
    """The decision of one camera's adaptive image channel (module docstring).

    Parameters
    ----------
    config
        the channel's parameters.
    period
        the camera's own frame period (s): the fastest rate.
    """

    def __init__(self, config: ChannelConfig, period: float) -> None:
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"period: expected a positive number, got {period!r}")
        self.config = config
        self.nominal_period = float(period)
        self.max_period = config.max_period_factor * self.nominal_period
        self.period = self.nominal_period
        self.budget = math.inf  # bytes per frame; nothing measured yet: the best rung
        self.state = "ok"
        self._last_change = self._period_change = -math.inf
        self._next_due = -math.inf
        self._flight: dict[float, tuple[float, int]] = {}  # frame t -> (published, bytes)
        self._given_up: dict[float, tuple[float, int]] = {}  # expired, still measured if acked
        self._busy_until = -math.inf
        self._samples: deque[tuple[int, float]] = deque(maxlen=config.window)  # bytes, busy s
        self._delays: deque[float] = deque(maxlen=config.window)
        self._cheapest: float | None = None  # bytes of the last frame sent at the cheapest rung
        self._last: Rung = self.rungs()[0]
        # what summary.json reports
        self.frames_sent = self.frames_acked = self.frames_lost = self.bytes_sent = 0
        self.frames_held = 0  # not sent: even the floor would have arrived late
        self._probe_due = -math.inf
        self.delays: list[float] = []
        self.used: list[tuple[int, float, float]] = []  # (quality, scale, crop) per frame sent
        self.cannot_carry_s = 0.0
        self.max_outstanding = 0  # frames unacknowledged at once (given-up ones included)
        self._state_since = 0.0

    # ------------------------------------------------------------------ the ladder

    def rungs(self, roi: bool = False) -> tuple[Rung, ...]:
        """Rungs from the best to the cheapest: quality down to the floor, then (``roi``: the
        gimbal tracks a target at the image centre) the centre crop, then lower resolutions."""
        c = self.config
        qs = list(range(c.quality, c.floor, -c.quality_step)) + [c.floor]
        out = [Rung(q) for q in qs]
        crop = c.roi if roi and c.roi < 1 else 1.0
        if crop < 1:
            out.append(Rung(c.floor, 1.0, crop))
        out += [Rung(c.floor, s, crop) for s in c.scales[1:]]
        return tuple(out)

    # ------------------------------------------------------------------ sending

    def may_send(self, t: float) -> bool:
        """Whether a frame sensed at ``t`` goes out (its period is due and there is room in
        flight). A True answer reserves the slot: call :meth:`sent` when it is published."""
        n = len(self._flight)
        if t < self._next_due - 1e-9 or n >= self.config.max_in_flight:
            return False
        if n + len(self._given_up) > self.config.max_in_flight:
            return False  # one frame given up may still be on its way: one more, not two
        if self.late():
            if t < self._probe_due - 1e-9:
                self.frames_held += 1
                self._next_due = t + self.period
                return False
            self._probe_due = t + self.config.probe_period
        self._flight[float(t)] = (float(t), 0)
        self._next_due = t + self.period
        self.max_outstanding = max(self.max_outstanding, len(self._flight) + len(self._given_up))
        return True

    def sent(self, t: float, published: float, nbytes: int, rung: Rung) -> None:
        """The frame sensed at ``t`` went out at ``published`` with ``nbytes`` at ``rung``."""
        self._flight[float(t)] = (float(published), int(nbytes))
        self.frames_sent += 1
        self.bytes_sent += int(nbytes)
        self.used.append((rung.quality, rung.scale, rung.crop))
        self._last = rung
        cheapest = rung.quality == self.config.floor and rung.scale == self.config.scales[-1]
        # the size of the cheapest rung decides the rate; a better rung fitted: the full rate
        over = cheapest and nbytes > self.budget
        self._cheapest = float(nbytes) if over else None

    def expire(self, now: float) -> None:
        """Give up frames unacknowledged for ``lost_after`` seconds (call it as time passes)."""
        c = self.config
        old = [t for t, (pub, _) in self._flight.items() if now - pub > c.lost_after]
        for t in old:
            pub, nbytes = self._given_up[t] = self._flight.pop(t)
            self.frames_lost += 1
            # n bytes not through in lost_after s: the goodput is below n / lost_after
            bound = nbytes / c.lost_after
            self.budget = min(
                self.budget, c.utilisation * bound * self.nominal_period, bound * c.delay_target
            )
            self._last_change = now
        for t in [k for k, (pub, _) in self._given_up.items() if now - pub > 4 * c.lost_after]:
            del self._given_up[t]  # truly lost: it no longer holds a place in flight

    # ------------------------------------------------------------------ feedback

    def acked(self, t: float, now: float) -> None:
        """The AIIP acknowledged the frame sensed at ``t``; ``now`` is the vehicle's mission
        time at the acknowledgement's arrival."""
        entry = self._flight.pop(float(t), None)
        if entry is None:  # given up but come through after all: a measurement still
            entry = self._given_up.pop(float(t), None)
            if entry is None:
                return
            self.frames_lost -= 1
        for older in [k for k in self._flight if k < t]:  # overtaken: lost on the way
            del self._flight[older]
            self.frames_lost += 1
        published, nbytes = entry
        busy = now - max(published, self._busy_until)
        self._busy_until = max(self._busy_until, now)
        if busy > 0 and nbytes > 0:
            self._samples.append((nbytes, busy))
        delay = max(0.0, now - published)
        self._delays.append(delay)
        self.delays.append(delay)
        self.frames_acked += 1
        self._decide(now, delay)

    def set_max_period(self, max_period: float, now: float) -> None:
        """The control centre allows frames as far apart as ``max_period`` s."""
        if math.isfinite(max_period) and max_period > 0:
            self.max_period = max(self.nominal_period, float(max_period))
            self._decide(now, None)

    def late(self) -> bool:
        """Whether one frame of the cheapest rung would take longer than the delay bound at the
        measured goodput (the channel then holds frames, but for a probe)."""
        g = self.goodput()
        return (
            self.state == "cannot_carry"
            and self._cheapest is not None
            and g is not None
            and (g <= 0 or self._cheapest / g > self.config.delay_bound)
        )

    def frame_budget(self) -> float:
        """The budget (bytes) of the next frame: :attr:`budget`, or more for a size probe."""
        c = self.config
        probe = c.size_probe_every > 0 and self.frames_sent % c.size_probe_every == 1
        if probe and math.isfinite(self.budget) and self.state != "cannot_carry":
            return self.budget * c.size_probe_factor
        return self.budget

    def goodput(self) -> float | None:
        """Measured bytes/s (None before two acknowledged frames).

        The plain estimate (bytes over busy time) counts each frame's round trip as busy: a
        stop-and-wait channel of small frames then reads a fraction of the link (measured on
        the modem: 1.5-2 kB/s where ~5 kB/s were free) and its budget stays small. When the
        window holds frames of different sizes (the size probes), the busy time is fitted as
        ``latency + bytes / G`` and ``G`` is taken, up to ``max_fit_gain`` times the plain
        estimate.
        """
        if len(self._samples) < 2:
            return None
        b, s = np.asarray(self._samples, np.float64).T
        plain = float(b.sum() / s.sum())
        if len(b) >= 4 and b.max() >= 1.4 * b.min():
            slope, latency = np.polyfit(b, s, 1)
            if slope > 0 and latency >= 0:
                return float(min(1.0 / slope, self.config.max_fit_gain * plain))
        return plain

    def delay_p95(self) -> float:
        return float(np.percentile(self._delays, 95)) if self._delays else 0.0

    def _decide(self, now: float, delay: float | None) -> None:
        c = self.config
        g = self.goodput()
        if g is None or g <= 0:
            return
        usable = c.utilisation * g
        budget = min(usable * self.nominal_period, g * c.delay_target)
        if delay is not None and delay > c.delay_bound and math.isfinite(self.budget):
            budget = min(budget, self.budget * 0.5)  # late anyway: cut at once
        if budget < self.budget or (
            now - self._last_change >= c.hold and budget >= self.budget * c.up_factor
        ):
            self.budget, self._last_change = budget, now
        period, carry = self.nominal_period, True
        if self._cheapest is not None:  # the cheapest rung does not fit: lower the rate
            need = self._cheapest / usable
            period = min(max(period, need), self.max_period)
            carry = need <= self.max_period + 1e-9 and self._cheapest / g <= c.delay_bound
        if period > self.period + 1e-9 or (
            now - self._period_change >= c.hold and period * c.up_factor <= self.period
        ):
            self.period, self._period_change = period, now
        adapted = self._last != self.rungs()[0] or self.period > self.nominal_period + 1e-9
        state = "cannot_carry" if not carry else ("adapting" if adapted else "ok")
        if state != self.state:
            if self.state == "cannot_carry":
                self.cannot_carry_s += now - self._state_since
            self.state, self._state_since = state, now

    # ------------------------------------------------------------------ report

    def report(self, now: float) -> dict:
        """summary.json's entry: frames sent / acknowledged / lost, bytes, the qualities and
        resolutions used, delay p50 / p95 (s), the time spent unable to carry the floor."""
        used = np.asarray(self.used, np.float64).reshape(-1, 3)
        d = np.asarray(self.delays, np.float64)
        cc = self.cannot_carry_s + (now - self._state_since if self.state == "cannot_carry" else 0)

        def hist(col: np.ndarray) -> dict[str, int]:
            vals, counts = np.unique(col, return_counts=True)
            return {f"{v:g}": int(n) for v, n in zip(vals, counts, strict=True)}

        g = self.goodput()
        return {
            "sent": self.frames_sent,
            "held": self.frames_held,
            "acked": self.frames_acked,
            "lost": self.frames_lost,
            "max_outstanding": self.max_outstanding,
            "bytes": self.bytes_sent,
            "floor": self.config.floor,
            "quality": hist(used[:, 0]),
            "scale": hist(used[:, 1]),
            "crop": hist(used[:, 2]),
            "quality_min": int(used[:, 0].min()) if used.size else None,
            "delay_p50_s": round(float(np.percentile(d, 50)), 3) if d.size else None,
            "delay_p95_s": round(float(np.percentile(d, 95)), 3) if d.size else None,
            "delay_max_s": round(float(d.max()), 3) if d.size else None,
            "goodput_Bps": None if g is None else round(g, 1),
            "period_s": round(self.period, 3),
            "state": self.state,
            "cannot_carry_s": round(cc, 1),
        }
