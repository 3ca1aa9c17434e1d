"""``comets launch`` / ``comets node``: mission files, the node plan and commands (quick).

The end-to-end runs are in test_launch_e2e.py (Ctrl-C and a killed launcher; launch vs
embedded is slow) and test_netns.py (netns)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from deploy import node_commands
from deploy.mission_file import MissionFileError, load_mission_file
from deploy.node_commands import node_command
from deploy.node_process import open_board
from deploy.plan import GROUND, hosts_of, plan
from uav_sim.scenario import load_scenario

REPO = Path(__file__).resolve().parents[2]
LOUSA = REPO / "deploy" / "missions" / "lousa.toml"
SMALL = REPO / "tests" / "deploy" / "data" / "small.toml"


def write_mission(tmp_path: Path, body: str, name: str = "m.toml") -> Path:
    path = tmp_path / name
    path.write_text(body)
    return path


def test_lousa_mission_file_plans_every_node():
    mf = load_mission_file(LOUSA)
    assert mf.name == "lousa" and mf.scenario == "lousa"
    scenario = load_scenario(mf.scenario)
    specs = plan(mf, scenario)
    names = [s.name for s in specs]
    vehicles = [v.name for v in scenario.vehicles]
    assert names[: len(vehicles)] == [f"sim-{v}" for v in vehicles]
    assert set(names) == {
        *(f"sim-{v}" for v in vehicles),
        "aiip-heliv-ir",
        "aiip-heliv-visual",
        "aiip-marvin-photo",
        "dacle",
        "control",
    }
    hosts = {s.name: s.host for s in specs}
    assert hosts["aiip-marvin-photo"] == "marvin"  # on_board = true
    assert hosts["aiip-heliv-ir"] == GROUND and hosts["dacle"] == GROUND
    assert all(hosts[f"sim-{v}"] == v for v in vehicles)
    assert sum(s.clock for s in specs) == 1  # exactly one vehicle writes the clock
    assert hosts_of(specs) == [GROUND, *vehicles]


def test_relative_scenario_path_and_defaults(tmp_path):
    (tmp_path / "sc").mkdir()
    (tmp_path / "sc" / "small.toml").write_text(SMALL.read_text())
    mf = load_mission_file(write_mission(tmp_path, '[mission]\nscenario = "sc/small.toml"\n'))
    assert Path(mf.scenario) == (tmp_path / "sc" / "small.toml").resolve()
    assert mf.name == "m" and mf.seed is None and mf.speed is None
    specs = plan(mf, load_scenario(mf.scenario))
    assert all(s.host == GROUND for s in specs if not s.is_vehicle)  # unlisted: on the ground


@pytest.mark.parametrize(
    ("body", "needle"),
    [
        ("[mission]\n", "scenario"),
        ('scenario = "lousa"\n', "[mission]"),
        ('[mission]\nscenario = "lousa"\nseed = "one"\n', "seed"),
        ('[mission]\nscenario = "lousa"\nobserve_time = -1\n', "observe_time"),
        ('[mission]\nscenario = "lousa"\nspeeed = 2\n', "speeed"),
        (
            '[mission]\nscenario = "lousa"\n[[aiip]]\nuav = "heliv"\ncam = "ir"\non_board = 1\n',
            "on_board",
        ),
        ('[mission]\nscenario = "lousa"\n[vehicles]\n', "vehicles"),
        ("[mission\n", "TOML"),
    ],
)
def test_bad_mission_file_names_the_problem(tmp_path, body, needle):
    with pytest.raises(MissionFileError, match=None) as err:
        load_mission_file(write_mission(tmp_path, body))
    assert needle in str(err.value)


def test_aiip_of_unknown_camera_is_refused(tmp_path):
    body = '[mission]\nscenario = "lousa"\n[[aiip]]\nuav = "karma"\ncam = "left"\non_board = true\n'
    mf = load_mission_file(write_mission(tmp_path, body))
    with pytest.raises(MissionFileError, match="karma/left"):
        plan(mf, load_scenario(mf.scenario))


def test_node_commands():
    mf = load_mission_file(LOUSA)
    specs = {s.name: s for s in plan(mf, load_scenario(mf.scenario))}
    kw = dict(scenario="lousa", seed=5, mission="m5", connect="tcp/10.77.0.1:7447", out="/r")
    clock = next(s for s in specs.values() if s.clock)
    cmd = node_command(clock, speed=2.0, **kw)
    assert cmd[:3] == ["comets", "node", clock.name]
    assert "--clock" in cmd and cmd[cmd.index("--speed") + 1] == "2.0"
    assert cmd[cmd.index("--config") + 1].endswith("uav-client.json5")
    dacle = node_command(specs["dacle"], listen="tcp/10.77.0.2:0", **kw)
    assert dacle[dacle.index("--out") + 1] == "/r"
    assert dacle[dacle.index("--config") + 1].endswith("ground-peer.json5")
    assert "--clock" not in dacle and "--speed" not in dacle
    aiip = node_command(specs["aiip-marvin-photo"], **kw)
    assert "--out" not in aiip and aiip[aiip.index("--connect") + 1] == "tcp/10.77.0.1:7447"
    onboard = node_command(clock, local_router="tcp/127.0.0.1:7500", **kw)
    assert onboard[onboard.index("--local-router") + 1] == "tcp/127.0.0.1:7500"
    assert "--local-router" not in node_command(specs["dacle"], local_router="tcp/x:1", **kw)


def test_a_vehicle_host_reaches_the_mission_through_its_on_board_router():
    """The vehicle opens the on-board router (connected to the mission router); its on-board
    AIIP connects to it on the vehicle's loopback, so frames never cross the air link."""
    from deploy.launch import Launcher, LaunchOptions

    lockstep = Launcher(LaunchOptions(LOUSA)).role_commands("marvin", "tcp/10.77.0.1:7447", "m5")
    assert not any("--local-router" in cmd for _, cmd in lockstep)
    launcher = Launcher(LaunchOptions(LOUSA, realtime=True))
    cmds = dict(launcher.role_commands("marvin", "tcp/10.77.0.1:7447", "m5"))
    sim, aiip = cmds["sim-marvin"], cmds["aiip-marvin-photo"]
    local = sim[sim.index("--local-router") + 1]
    assert local.startswith("tcp/127.0.0.1:")
    assert sim[sim.index("--connect") + 1] == "tcp/10.77.0.1:7447"
    assert aiip[aiip.index("--connect") + 1] == local and "--local-router" not in aiip
    ground = dict(launcher.role_commands("ground", "tcp/10.77.0.1:7447", "m5"))
    heliv_ir = ground["aiip-heliv-ir"]
    assert heliv_ir[heliv_ir.index("--connect") + 1] == "tcp/10.77.0.1:7447"
    # Marvin's photo AIIP is on board: its frames get no image channel (Heliv's do)
    assert sim[sim.index("--on-board") + 1] == "photo"
    heliv = dict(launcher.role_commands("heliv", "tcp/10.77.0.1:7447", "m5"))["sim-heliv"]
    assert "--on-board" not in heliv
    assert "--on-board" not in dict(lockstep)["sim-marvin"]


def test_on_board_cameras_get_no_image_channel():
    from deploy import nodes
    from uav_sim.world import World

    world = World("lousa", cameras=False)
    every = nodes.image_channels(world, {"marvin", "heliv"})
    assert set(every) == {("marvin", "photo"), ("heliv", "ir"), ("heliv", "visual")}
    ground = nodes.image_channels(world, {"marvin", "heliv"}, {("marvin", "photo")})
    assert set(ground) == {("heliv", "ir"), ("heliv", "visual")}


def test_zenoh_configs_are_accepted_by_the_blackboard():
    from blackboard.config import build_config

    configs = (("router", "router"), ("ground-peer", "peer"), ("uav-client", "client"))
    for name, mode in (*configs, ("uav-router", "client")):
        path = node_commands.ZENOH_DIR / f"{name}.json5"
        conf, listen = build_config(mode, ("tcp/127.0.0.1:7447",), (), path)
        assert conf.get_json("mode") == f'"{mode}"'
        assert conf.get_json("scouting/multicast/enabled") == "false"
        assert conf.get_json("connect/endpoints") == '["tcp/127.0.0.1:7447"]'
        assert (listen == []) == (name == "uav-client")  # the on-board gateway listens


def test_node_opens_in_the_mode_of_its_config(tmp_path):
    from blackboard.mesh import open_router

    router, endpoints = open_router()
    try:
        bb = open_board(
            "t",
            "g",
            connect=endpoints[0],
            listen="tcp/127.0.0.1:0",
            config=node_commands.GROUND_CONFIG,
        )
        assert bb.mode == "peer"
        bb.close()
        bb = open_board("t", "u", connect=endpoints[0], config=node_commands.UAV_CONFIG)
        assert bb.mode == "client"
        bb.close()
    finally:
        router.close()


def test_on_board_router_keeps_frames_off_the_link():
    """A vehicle's on-board router: its on-board AIIP gets the frames on the vehicle, the
    ground gets the AIIP's measures, and the frames never cross the (proxied) link."""
    import time

    from blackboard import Channel
    from blackboard.config import free_port
    from blackboard.mesh import open_router
    from deploy.linkproxy import LinkProxy
    from deploy.node_process import NodeOptions, NodeProcess

    router, endpoints = open_router()
    proxy = LinkProxy(endpoints[0]).start()
    local = f"tcp/127.0.0.1:{free_port()}"
    opts = NodeOptions(
        "sim-heliv",
        str(SMALL),
        mission="t",
        connect=proxy.endpoint,
        realtime=True,
        config=str(node_commands.UAV_CONFIG),
        local_router=local,
    )
    proc = NodeProcess(opts)
    boards = []
    try:
        vehicle = proc._open("heliv")
        aiip = open_board("t", "aiip-heliv-ir", connect=local, config=node_commands.UAV_CONFIG)
        ground = open_board("t", "dacle", connect=endpoints[0])
        boards = [aiip, ground]
        frames, measures = [], []
        aiip.watch("uav/heliv/cam/ir/frame", frames.append)
        ground.watch("aiip/heliv/ir/measures", measures.append)
        time.sleep(1.0)
        # the on-board gateway (a Zenoh client) may forward a publication upstream before it
        # has the ground's interest: one frame crossed once in two CI runs. Warm the route up
        # first; what is measured is the steady state, where no frame crosses.
        vehicle.write("uav/heliv/cam/ir/frame", bytes([9]) * 20_000, Channel.BULK)
        time.sleep(1.0)
        frames.clear()
        up0 = proxy.stats()["up"]["bytes"]
        for i in range(5):
            vehicle.write("uav/heliv/cam/ir/frame", bytes([i]) * 20_000, Channel.BULK)
            time.sleep(0.1)
        aiip.write("aiip/heliv/ir/measures", {"n": 5}, Channel.CONTROL)
        deadline = time.monotonic() + 10.0
        while (len(frames) < 5 or not measures) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert len(frames) == 5 and len(measures) == 1
        assert proxy.stats()["up"]["bytes"] - up0 < 20_000  # not one frame crossed the link
    finally:
        for bb in boards:
            bb.close()
        proc.close(linger=0.0)
        proxy.close()
        router.close()


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "deploy", *args], capture_output=True, text=True, timeout=120
    )


def test_node_cli_refuses_an_unknown_node():
    res = run_cli("node", "sim-zeppelin", "--scenario", str(SMALL), "--connect", "tcp/127.0.0.1:1")
    assert res.returncode == 2
    assert "sim-zeppelin" in res.stderr and "sim-heliv" in res.stderr


def test_launch_cli_reports_a_bad_mission_file(tmp_path):
    path = write_mission(tmp_path, '[mission]\nscenario = "atlantis"\n')
    res = run_cli("launch", str(path), "--out", str(tmp_path / "out"))
    assert res.returncode == 2 and "atlantis" in res.stderr
    res = run_cli("launch", str(LOUSA), "--role", "moon")
    assert res.returncode == 2 and "--role" in res.stderr


def test_the_router_rate_limit_is_for_lockstep_launches_only():
    """Free-running, a link's backlog arrives in bursts that a frequency filter would cut."""
    from deploy.launch import Launcher, LaunchOptions

    assert Launcher(LaunchOptions(LOUSA)).router_rate_limit == 200.0
    assert Launcher(LaunchOptions(LOUSA, rate_limit=50.0)).router_rate_limit == 50.0
    assert Launcher(LaunchOptions(LOUSA, realtime=True)).router_rate_limit == 0.0
