"""The adaptive image channel's decision (paper §2.2) over an emulated link, in mission time."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uav_sim.image_channel import ChannelConfig, ImageChannel, Rung

PERIOD = 0.5


def frame_bytes(rung: Rung, base: float = 9000.0) -> int:
    """A JPEG size model: smaller with quality, and with the pixels kept."""
    return int(base * (rung.quality / 75.0) ** 1.2 * (rung.scale * rung.crop) ** 2) + 200


class Link:
    """A FIFO link of ``rate`` bytes/s and one-way ``delay`` s (frames serialized in order)."""

    def __init__(self, rate: float, delay: float = 0.1) -> None:
        self.rate, self.delay = rate, delay
        self.free_at = 0.0
        self.acks: list[tuple[float, float]] = []  # (ack arrival at the vehicle, frame t)

    def send(self, t: float, nbytes: int) -> None:
        start = max(t, self.free_at)
        self.free_at = start + nbytes / self.rate
        self.acks.append((self.free_at + 2 * self.delay, t))


def run(
    ch: ImageChannel, link: Link, t0: float, t1: float, *, roi: bool = False
) -> list[tuple[float, Rung, int]]:
    """Sense every PERIOD from t0 to t1: deliver due acknowledgements, send what may go (the
    best rung within the budget, as the encoder picks). Returns (t, rung, bytes) per frame."""
    out = []
    for t in np.arange(t0, t1, PERIOD):
        due = sorted(a for a in link.acks if a[0] <= t)
        link.acks = [a for a in link.acks if a[0] > t]
        for at, ft in due:
            ch.acked(ft, at)
        ch.expire(t)
        # never a growing queue: the frame in flight, and at most one given up that may still
        # be on its way (a frame older than 4 x lost_after counts as gone)
        recent = [a for a in link.acks if a[1] > t - 4 * ch.config.lost_after]
        assert len(recent) <= ch.config.max_in_flight + 1
        if not ch.may_send(t):
            continue
        rungs = ch.rungs(roi)
        fit = [r for r in rungs if frame_bytes(r) <= ch.frame_budget()]
        rung = fit[0] if fit else rungs[-1]
        n = frame_bytes(rung)
        ch.sent(t, t, n, rung)
        link.send(t, n)
        out.append((t, rung, n))
    return out


def delays(ch: ImageChannel, since: int) -> np.ndarray:
    return np.asarray(ch.delays[since:])


def test_fast_link_keeps_the_cameras_own_settings() -> None:
    ch = ImageChannel(ChannelConfig(quality=75, floor=40), PERIOD)
    sent = run(ch, Link(200_000.0, 0.01), 0.0, 60.0)
    assert {r for _, r, _ in sent} == {Rung(75)}
    assert len(sent) == 120 and ch.state == "ok" and ch.period == PERIOD
    assert ch.frames_lost == 0 and ch.frames_acked >= 119


def test_adapts_down_when_goodput_drops_and_up_when_it_recovers() -> None:
    ch = ImageChannel(ChannelConfig(quality=75, floor=40), PERIOD)
    link = Link(200_000.0, 0.05)
    run(ch, link, 0.0, 30.0)
    assert ch.state == "ok"
    link.rate = 3_000.0  # a 24 kbit/s modem
    n0 = len(ch.delays)
    slow = run(ch, link, 30.0, 150.0)
    late = [r for t, r, _ in slow if t > 60.0]
    assert all(r.quality >= 40 for _, r, _ in slow)  # never below the floor
    assert min(r.scale for r in late) < 1.0  # resolution lowered
    assert ch.state == "adapting"
    settled = delays(ch, n0 + 20)
    assert np.percentile(settled, 95) <= 2.0, settled
    link.rate = 200_000.0
    back = run(ch, link, 150.0, 220.0)
    assert back[-1][1] == Rung(75) and ch.period == PERIOD and ch.state == "ok"


def test_rate_is_lowered_when_the_floor_at_the_smallest_scale_does_not_fit() -> None:
    cfg = ChannelConfig(quality=75, floor=40)
    ch = ImageChannel(cfg, PERIOD)
    cheapest = frame_bytes(ch.rungs()[-1])
    link = Link(1.6 * cheapest, 0.05)  # the cheapest frame fits ~1.6 times a second
    sent = run(ch, link, 0.0, 200.0)
    assert ch.period > PERIOD and ch.state == "adapting"
    assert sent[-1][1] == ch.rungs()[-1]
    assert all(r.quality >= cfg.floor for _, r, _ in sent)
    gaps = np.diff([t for t, _, _ in sent[-20:]])
    assert gaps.min() >= ch.period - 1e-9


def test_a_floor_frame_slower_than_the_delay_bound_cannot_be_carried() -> None:
    ch = ImageChannel(ChannelConfig(quality=75, floor=40), PERIOD)
    cheapest = frame_bytes(ch.rungs()[-1])
    run(ch, Link(cheapest / 3.0, 0.05), 0.0, 200.0)  # 3 s per frame > the 2 s bound
    assert ch.state == "cannot_carry"
    ch.set_max_period(30.0, 200.0)  # a lower rate does not make one frame faster
    assert ch.late()
    held = ch.frames_held
    sent = run(ch, Link(cheapest / 3.0, 0.05), 200.0, 300.0)
    assert ch.state == "cannot_carry"
    # a frame known to arrive late is held: one probe per probe_period re-measures the link
    assert len(sent) <= 100.0 / ch.config.probe_period + 1
    assert ch.frames_held > held and ch.report(300.0)["held"] == ch.frames_held
    # the link comes back: the probes see it, the channel carries the floor again
    run(ch, Link(cheapest * 20.0, 0.05), 300.0, 500.0)
    assert ch.state != "cannot_carry" and not ch.late()


def test_reports_cannot_carry_and_obeys_a_longer_period() -> None:
    ch = ImageChannel(ChannelConfig(quality=75, floor=40, max_period_factor=2.0), PERIOD)
    cheapest = frame_bytes(ch.rungs()[-1])
    link = Link(cheapest / 1.5, 0.05)  # one cheapest frame every 1.5 s at most
    run(ch, link, 0.0, 120.0)
    assert ch.state == "cannot_carry" and ch.period == pytest.approx(1.0)
    assert all(q >= 40 for q, _, _ in ch.used)
    ch.set_max_period(8.0, 120.0)  # the control centre allows a lower rate
    run(ch, link, 120.0, 300.0)
    assert ch.state == "adapting" and 1.5 < ch.period <= 8.0
    rep = ch.report(300.0)
    assert rep["cannot_carry_s"] > 0 and rep["quality_min"] >= 40


def test_region_of_interest_comes_before_lower_resolution() -> None:
    ch = ImageChannel(ChannelConfig(quality=75, floor=60, roi=0.6), PERIOD)
    rungs = ch.rungs(roi=True)
    assert [r.quality for r in rungs[:4]] == [75, 70, 65, 60]
    assert rungs[4] == Rung(60, 1.0, 0.6) and all(r.crop == 0.6 for r in rungs[4:])
    assert all(r.crop == 1.0 for r in ch.rungs(roi=False))
    sizes = [frame_bytes(r) for r in rungs]
    assert sizes == sorted(sizes, reverse=True)


def test_no_oscillation_at_steady_goodput() -> None:
    """The setting stays put (the size probes, one frame in ``size_probe_every`` offered more,
    aside)."""
    ch = ImageChannel(ChannelConfig(quality=75, floor=40), PERIOD)
    sent = run(ch, Link(5_000.0, 0.05), 0.0, 300.0)
    every = ch.config.size_probe_every
    late = [r for i, (t, r, _) in enumerate(sent) if t > 100.0 and i % every != 1]
    changes = sum(a != b for a, b in zip(late, late[1:], strict=False))
    assert changes <= len(late) // 10, changes


def test_size_probes_measure_the_link_not_the_round_trip() -> None:
    """Small frames on a link of long delay: busy time is mostly the round trip. With the
    size probes the goodput is the link's rate (within 10 %); without, it reads a third."""
    link_rate = 4_000.0
    probed = ImageChannel(ChannelConfig(quality=75, floor=40), PERIOD)
    plain = ImageChannel(ChannelConfig(quality=75, floor=40, size_probe_every=0), PERIOD)
    run(probed, Link(link_rate, 0.15), 0.0, 120.0, roi=True)
    run(plain, Link(link_rate, 0.15), 0.0, 120.0, roi=True)
    assert abs(probed.goodput() - link_rate) < 0.1 * link_rate, probed.goodput()
    assert plain.goodput() < 0.5 * link_rate
    assert probed.budget > 2 * plain.budget
    assert probed.delay_p95() <= probed.config.delay_bound


def test_a_lost_frame_is_given_up_and_counted() -> None:
    ch = ImageChannel(ChannelConfig(quality=75, floor=40, lost_after=2.0), PERIOD)
    assert ch.may_send(0.0)
    ch.sent(0.0, 0.0, 5000, Rung(75))
    assert not ch.may_send(1.0)
    ch.expire(2.5)
    assert ch.frames_lost == 1 and ch.may_send(2.5)


@pytest.mark.parametrize(
    "kw",
    [
        {"floor": 80, "quality": 75},
        {"floor": 0},
        {"scales": (0.5, 1.0)},
        {"scales": ()},
        {"delay_target": math.nan},
        {"utilisation": 1.5},
        {"max_in_flight": 0},
        {"roi": 0.0},
    ],
)
def test_bad_configuration_is_refused(kw: dict) -> None:
    with pytest.raises(ValueError):
        ChannelConfig(**kw)


def test_bad_period_is_refused() -> None:
    with pytest.raises(ValueError, match="period"):
        ImageChannel(ChannelConfig(), math.nan)
