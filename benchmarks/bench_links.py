"""``comets bench links``: what degraded links cost.

- **Control latency on a saturated 64 kbit/s link**, with the bandwidth assignment of
  ``blackboard/qos.py`` (control records INTERACTIVE_HIGH, frames DATA_LOW) against the same
  traffic without it (everything at one priority): a UAV session behind a
  :class:`deploy.linkproxy.LinkProxy` floods JPEG-sized frames (DROP) while it sends a small
  control record every 100 ms (BLOCK); a reader next to the router timestamps them. The link
  keeps its real figures (64 kbit/s, 100 ms one way).
- **Liveliness under saturation**: how often the reader saw the saturated UAV's liveliness
  token vanish (a live node looking dead), with and without the assignment.
- **Failover**: a UAV with two links (each its own proxy, both in its connect endpoints); the
  one in use dies, reset (connections refused) or silent (held); seconds until control records
  arrive through the other.
- **Bytes/s per UAV, AIIP on the ground vs on board** (the trade-off of the paper's Figure 3):
  Heliv observing the fire for a few simulated seconds; the records that cross its link are the
  JPEG frames (AIIP on the ground) or only the measures and views (AIIP on board). Sizes are the
  msgpack encoding of each record's value (the blackboard's envelope adds some 30 bytes).
- **The adaptive image channel** (paper §2.2) between the two: Heliv's frames through
  :class:`uav_sim.image_channel.ImageChannel` over a FIFO model of the 64 kbit/s modem (the
  share its poses and Zenoh leave, ``FRAME_SHARE``), bytes/s against the frames at the
  cameras' own settings and against the AIIP on board, and the frames' delay p95 against the
  channel's 2 s bound.
- **Recovery** (:mod:`benchmarks.links_recovery`): seconds until every client is back after the
  router is killed and restarted, and until every replica agrees after a partition of the fleet
  heals (20 s; 8 s with ``--quick``), against the issue's bounds of 5 s and 3 s.
"""

from __future__ import annotations

import json
import threading
import time

import msgpack
import numpy as np
import zenoh

from benchmarks.harness import Row
from benchmarks.links_recovery import partition_heal_agreement, router_restart_rejoin
from blackboard.config import build_config
from deploy.linkproxy import LinkParams, LinkProxy, parse_endpoint

RATE = 64_000.0
DELAY = 0.1
FRAME_BYTES = 6_000
CONTROL_PERIOD = 0.1
#: The UAV session's link settings for a narrowband modem: small batches and a small kernel
#: send buffer, so a control record waits behind at most a batch, not behind seconds of frames.
MODEM_LINK = {
    "tx": {"batch_size": 1024, "lease": 6000, "keep_alive": 4},
    "tcp": {"so_sndbuf": 2048},
}


def _session(mode: str, connect: list[str], listen: list[str], link: dict | None) -> zenoh.Session:
    conf, _ = build_config(mode, connect, listen)
    if link is not None:
        conf.insert_json5("transport/link", json.dumps(link))
        # an air-ground link shares no memory with the ground: without this, payloads over
        # 3 KiB would go through shared memory on this one host and never cross the link
        conf.insert_json5("transport/shared_memory/enabled", "false")
    return zenoh.open(conf)


def saturated_control_latency(assigned: bool, seconds: float) -> dict[str, float]:
    """Control latency percentiles (ms) and liveliness drops on a saturated modem link."""
    router_conf, listen = build_config("router")
    router = zenoh.open(router_conf)
    proxy = LinkProxy(parse_endpoint(listen[0]), LinkParams(rate_bps=RATE, delay_s=DELAY)).start()
    ground = _session("client", listen, [], None)
    uav = _session("client", [proxy.endpoint], [], MODEM_LINK)
    lat: list[float] = []
    drops = [0]
    try:

        def on_control(sample: zenoh.Sample) -> None:
            sent = float(sample.payload.to_bytes().decode())
            lat.append(time.time() - sent)

        measuring = threading.Event()

        def on_token(sample: zenoh.Sample) -> None:
            if sample.kind == zenoh.SampleKind.DELETE and measuring.is_set():
                drops[0] += 1

        ground.declare_subscriber("bench/control", on_control)
        ground.declare_subscriber("bench/frame", lambda s: None)  # the ground AIIP: it is sent
        ground.liveliness().declare_subscriber("bench/alive/**", on_token)
        uav.liveliness().declare_token("bench/alive/uav")
        hi = zenoh.Priority.INTERACTIVE_HIGH if assigned else zenoh.Priority.DATA
        lo = zenoh.Priority.DATA_LOW if assigned else zenoh.Priority.DATA
        control = uav.declare_publisher(
            "bench/control", priority=hi, congestion_control=zenoh.CongestionControl.BLOCK
        )
        # the bulk stream saturates the link: it blocks (it never gives up its share), so
        # what the control records see is the link full of frames
        frames = uav.declare_publisher(
            "bench/frame", priority=lo, congestion_control=zenoh.CongestionControl.BLOCK
        )
        time.sleep(1.0)
        stop = threading.Event()
        blob = bytes(FRAME_BYTES)

        def flood() -> None:
            while not stop.is_set():
                frames.put(blob)

        flooder = threading.Thread(target=flood, daemon=True)
        flooder.start()
        time.sleep(2.0)  # saturate first
        measuring.set()
        up0 = proxy.stats()["up"]["bytes"]
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            control.put(repr(time.time()).encode())
            time.sleep(CONTROL_PERIOD)
        up = proxy.stats()["up"]["bytes"] - up0
        time.sleep(3.0)  # the last control records arrive
        measuring.clear()
        stop.set()
        flooder.join(timeout=5.0)
    finally:
        for s in (uav, ground, router):
            s.close()
        proxy.close()
    arr = np.array(lat) * 1e3 if lat else np.array([np.nan])
    return {
        "p50": float(np.percentile(arr, 50)),
        "p99": float(np.percentile(arr, 99)),
        "received": float(len(lat)),
        "drops": float(drops[0]),
        "link_bps": up * 8 / seconds,
    }


def failover_time(mode: str) -> float:
    """Seconds from the death of a UAV's active link (of two: Wi-Fi and a modem, each its own
    proxy, both in its connect endpoints) to the first control record through the other."""
    from blackboard import Blackboard, Channel

    conf, listen = build_config("router")
    router = zenoh.open(conf)
    up = parse_endpoint(listen[0])
    wifi = LinkProxy(up, LinkParams(rate_bps=6e6, delay_s=0.005), name="wifi").start()
    modem = LinkProxy(up, LinkParams(rate_bps=RATE, delay_s=DELAY), name="modem").start()
    got: list[float] = []
    try:
        ground = Blackboard.open("bench-failover", "ground", mode="client", connect=listen[0])
        uav = Blackboard.open(
            "bench-failover", "uav", mode="client", connect=[wifi.endpoint, modem.endpoint]
        )
        ground.watch("uav/x/alarm", lambda r: got.append(time.monotonic()))
        time.sleep(1.5)
        active = wifi if wifi.stats()["open_connections"] else modem
        cut = 0.0
        for i in range(120):
            uav.write("uav/x/alarm", {"i": i}, Channel.CONTROL)
            time.sleep(0.05)
            if i == 10:
                cut = time.monotonic()
                active.down(mode)
        deadline = time.monotonic() + 30.0  # a silent link: the lease, then the other one
        while time.monotonic() < deadline and not any(t > cut + 0.05 for t in got):
            time.sleep(0.05)
        uav.close()
        ground.close()
    finally:
        wifi.close()
        modem.close()
        router.close()
    # a record written at the cut arrives over the other link: the gap in arrivals is failover
    after = [t for t in got if t > cut + 0.05]
    return (after[0] - cut) if after else float("nan")


def aiip_placement_bytes(steps: int) -> dict[str, float]:
    """Bytes per simulated second over Heliv's link: JPEG frames vs measures + views."""
    from aiip.detector import FireDetector
    from aiip.pipeline import FrameProcessor
    from comets_core.messages import Frame, Task
    from deploy import nodes
    from uav_sim.scenario import load_scenario

    scenario = load_scenario("lousa")
    world = nodes.make_world(scenario, scenario.seed)
    fire = world.fire_positions()[0]
    # Heliv holds where it is and looks at the fire with both cameras (frames stream)
    world.set_task(Task(t=0.0, uav="heliv", kind="hold", target=np.asarray(fire, float)))
    processors = {
        cam: FrameProcessor(FireDetector.load("ir" if cam == "ir" else "visual"), world.dem)
        for cam in ("ir", "visual")
    }
    ground = on_board = 0
    t0 = world.t
    for _ in range(steps):
        sensed = world.step(1.0)
        for f in sensed.frames:
            if f.uav != "heliv" or f.cam not in processors:
                continue
            value = f.to_dict()
            ground += len(msgpack.packb(value, use_bin_type=True, default=_plain))
            result = processors[f.cam].process(Frame.from_dict(value), 0)
            for rec in (result.measures.to_dict(), result.view.to_dict()):
                on_board += len(msgpack.packb(rec, use_bin_type=True, default=_plain))
    dt = max(world.t - t0, 1e-9)
    return {"ground": ground / dt, "on_board": on_board / dt}


#: Share of the modem left to Heliv's frames: its poses (2 Hz, ~350 B on the link), progress
#: and Zenoh's own traffic took ~1.5 kB/s of the 8 kB/s in the Lousa launch (docs/deploy.md).
FRAME_SHARE = 0.8


def adaptive_channel_bytes(seconds: float) -> dict[str, float]:
    """Heliv's frames through the adaptive image channel (free-running: :mod:`deploy.nodes`)
    over a FIFO model of the 64 kbit/s modem (``FRAME_SHARE`` of it, ``DELAY`` each way; both
    cameras share it): frame record bytes per simulated second, and the delay p95 (s)."""
    from comets_core.messages import Frame, Task
    from deploy import nodes
    from uav_sim.frame_encoding import encode_to_budget
    from uav_sim.scenario import load_scenario

    scenario = load_scenario("lousa")
    world = nodes.make_world(scenario, scenario.seed, lockstep=False)
    fire = world.fire_positions()[0]
    world.set_task(Task(t=0.0, uav="heliv", kind="hold", target=np.asarray(fire, float)))
    channels = nodes.image_channels(world, ["heliv"])
    for key, ch in channels.items():
        world.frame_gates[key] = ch.may_send
    rate = RATE / 8 * FRAME_SHARE
    free_at, acks, total = 0.0, [], 0
    t0 = world.t
    while world.t - t0 < seconds:
        sensed = world.step(0.1)
        for at, key, ft in sorted(a for a in acks if a[0] <= world.t):
            channels[key].acked(ft, at)
        acks = [a for a in acks if a[0] > world.t]
        for ch in channels.values():
            ch.expire(world.t)
        for raw in sensed.raw_frames:
            ch = channels[(raw.uav, raw.cam)]
            enc = encode_to_budget(raw.image, raw.camera, ch.rungs(raw.tracking), ch.frame_budget())
            frame = Frame(raw.t, raw.uav, raw.cam, enc.jpeg, enc.rung.quality, enc.camera, raw.pose)
            n = len(msgpack.packb(frame.to_dict(), use_bin_type=True, default=_plain))
            ch.sent(raw.t, raw.t, enc.nbytes, enc.rung)
            free_at = max(raw.t, free_at) + n / rate
            acks.append((free_at + 2 * DELAY, (raw.uav, raw.cam), raw.t))
            total += n
    delays = [d for ch in channels.values() for d in ch.delays]
    p95 = float(np.percentile(delays, 95)) if delays else float("nan")
    return {"bytes_per_s": total / max(world.t - t0, 1e-9), "delay_p95": p95}


def _plain(obj: object) -> object:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(type(obj).__name__)


def run(quick: bool) -> list[Row]:
    seconds = 6.0 if quick else 20.0
    rows: list[Row] = []
    with_qos = saturated_control_latency(True, seconds)
    without = saturated_control_latency(False, seconds)
    for q in ("p50", "p99"):
        rows.append(
            Row.compare(
                f"links.control_latency_{q}_64k_saturated",
                with_qos[q],
                "ms",
                "same link, one priority for all",
                without[q],
            )
        )
    rows.append(
        Row.compare(
            "links.liveliness_drops_64k_saturated",
            with_qos["drops"],
            "count",
            "same link, one priority for all",
            without["drops"],
        )
    )
    rows.append(
        Row.compare(
            "links.link_goodput_64k_saturated",
            with_qos["link_bps"],
            "bit/s",
            "link rate",
            RATE,
        )
    )
    rows.append(
        Row.compare(
            "links.failover_s_link_reset",
            failover_time("reset"),
            "s",
            "link silent (held): the 2 s lease decides",
            failover_time("hold"),
        )
    )
    placement = aiip_placement_bytes(4 if quick else 15)
    rows.append(
        Row.compare(
            "links.heliv_bytes_per_s_aiip_on_board",
            placement["on_board"],
            "B/s",
            "AIIP on the ground (frames cross the link)",
            placement["ground"],
        )
    )
    adaptive = adaptive_channel_bytes(20.0 if quick else 90.0)
    rows.append(
        Row.compare(
            "links.heliv_bytes_per_s_adaptive_channel_64k",
            adaptive["bytes_per_s"],
            "B/s",
            "AIIP on the ground, frames at the cameras' own quality and rate",
            placement["ground"],
        )
    )
    rows.append(
        Row.compare(
            "links.heliv_bytes_per_s_aiip_on_board_vs_adaptive",
            placement["on_board"],
            "B/s",
            "AIIP on the ground through the adaptive channel (64 kbit/s)",
            adaptive["bytes_per_s"],
        )
    )
    rows.append(
        Row.compare(
            "links.heliv_frame_delay_p95_adaptive_channel_64k",
            adaptive["delay_p95"],
            "s",
            "the channel's delay bound",
            2.0,
        )
    )
    rejoin = router_restart_rejoin()
    rows.append(
        Row.compare(
            "links.router_restart_rejoin_s",
            rejoin["seconds"],
            "s",
            "the issue's bound: every client back within 5 s",
            5.0,
        )
    )
    heal = partition_heal_agreement(cut_s=8.0 if quick else 20.0)
    rows.append(
        Row.compare(
            "links.partition_heal_agree_s",
            heal["seconds"],
            "s",
            "the issue's bound: every replica agrees within 3 s of the heal",
            3.0,
        )
    )
    return rows
