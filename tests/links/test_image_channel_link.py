"""The adaptive image channel over an emulated 64 kbit/s modem, free-running (paper §2.2).

Heliv alone on the small scenario, looking at the fire; its vehicle nodes reach the router
through the link proxy, its two AIIPs sit on the ground. The channel measures the link from
the AIIPs' acknowledgements and adapts: never below the floor, a bounded number of frames
outstanding, delays bounded (mission seconds, the clock the link is scaled to)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import zenoh

from blackboard import Blackboard
from blackboard.config import build_config
from comets_core.messages import ChannelStatus, Task
from deploy import nodes
from deploy.linkproxy import LinkParams, LinkProxy, parse_endpoint
from tests.links.conftest import wait_for
from uav_sim.node import SimulationNode

SMALL = Path(__file__).parents[1] / "deploy" / "data" / "small.toml"
UAV_CONFIG = Path(__file__).parents[2] / "deploy" / "zenoh" / "uav-client.json5"
SPEED = 4.0
WALL_S = 25.0


def narrowband_client_config(folder: Path) -> Path:
    """``uav-client.json5`` with the small batches and send buffer of the on-board router
    (``uav-router.json5``): here the vehicle's own session crosses the modem."""
    from deploy.zenoh_config import load_zenoh_config

    conf = load_zenoh_config(UAV_CONFIG)
    conf.insert_json5("transport/link/tx/batch_size", "1024")
    conf.insert_json5("transport/link/tcp/so_sndbuf", "2048")
    path = folder / "uav-narrowband.json5"
    path.write_text(str(conf))
    return path


def test_image_channel_adapts_to_a_radio_modem(tmp_path: Path) -> None:
    from uav_sim.scenario import load_scenario

    narrowband = narrowband_client_config(tmp_path)

    scenario = load_scenario(str(SMALL))
    world = nodes.make_world(scenario, scenario.seed, vehicles={"heliv"})
    topo = nodes.Topology.per_vehicle(world)
    fire = world.fire_positions()[0]
    start = world.vehicles["heliv"].state.position
    view = np.array([fire[0] - 40.0, fire[1] - 30.0, start[2]])
    world.set_task(Task(0.0, "heliv", "goto_view", waypoints=view[None], target=fire))

    conf, listen = build_config("router")
    router = zenoh.open(conf)
    endpoint = listen[0]
    modem = LinkParams(rate_bps=64_000, delay_s=0.1, jitter_s=0.02)
    proxy = LinkProxy(parse_endpoint(endpoint), modem.scaled(SPEED))
    proxy.start()
    opened: list[Blackboard] = []

    def board(name: str, via_link: bool) -> Blackboard:
        bb = Blackboard.open(
            "chan",
            name,
            mode="client",
            connect=(proxy.endpoint if via_link else endpoint,),
            config_file=str(narrowband) if via_link else None,
        )
        opened.append(bb)
        return bb

    statuses: list[ChannelStatus] = []
    try:
        ground = board("ground", False)
        ground.watch(
            "uav/*/cam/*/channel", lambda r: statuses.append(ChannelStatus.from_dict(r.value))
        )
        aiips = [
            nodes.build_aiip(board(nodes.aiip_name("heliv", c), False), world, topo, "heliv", c,
                             lockstep=False).start()
            for c in ("ir", "visual")
        ]  # fmt: skip
        vehicle, sim_bb = board("heliv", True), board("sim-heliv", True)
        assert wait_for(lambda: {"aiip-heliv-ir", "aiip-heliv-visual"} <= vehicle.nodes(), 15.0)
        sim = SimulationNode(
            world,
            {"heliv": vehicle},
            sim_bb,
            speed=SPEED,
            step=0.5,
            channels=nodes.image_channels(world, {"heliv"}),
        ).start()
        time.sleep(WALL_S)
        sim.halt()
        report = sim.stats()["image_channel"]
        sim.stop()
        received = {a.cam: a.stats()["received"] for a in aiips}
        for a in aiips:
            a.stop()
    finally:
        for bb in opened:
            bb.close()
        proxy.close()
        router.close()

    assert set(report) == {"heliv/ir", "heliv/visual"}
    top = world.vehicles["heliv"].model.camera("ir").quality
    for cam, r in report.items():
        qualities = [int(q) for q in r["quality"]]
        assert r["sent"] >= 5, (cam, r)
        assert min(qualities) >= r["floor"], (cam, r)  # never below the floor
        # it adapted: quality, resolution, region or rate lowered
        adapted = min(qualities) < top or min(map(float, r["scale"])) < 1.0 or r["period_s"] > 0.5
        assert adapted, (cam, r)
        assert r["max_outstanding"] <= 2, (cam, r)  # never a queue of frames
        assert r["acked"] >= 0.7 * r["sent"], (cam, r)
        assert received[cam.split("/")[1]] >= r["acked"]
        # freshest-frame delay bounded (mission s; generous: a shared 2-core machine)
        assert r["delay_p95_s"] is not None and r["delay_p95_s"] <= 6.0, (cam, r)
    # the channel told the ground when it changed state
    assert {(s.uav, s.cam) for s in statuses} == {("heliv", "ir"), ("heliv", "visual")}
    assert all(s.quality >= s.floor for s in statuses)
