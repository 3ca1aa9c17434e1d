"""compose.yaml and the Dockerfile against the launcher: one service per host of the Lousã
mission file, each running exactly what ``comets launch --role <host>`` runs."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from deploy.launch import Launcher, LaunchOptions
from deploy.mission_file import load_mission_file
from deploy.node_commands import role_command
from deploy.plan import GROUND, ROUTER, hosts_of, plan
from uav_sim.scenario import load_scenario

REPO = Path(__file__).resolve().parents[2]
MISSION = "deploy/missions/lousa.toml"


def interpolate(value: str) -> str:
    """Compose's ``${VAR:-default}`` with VAR unset."""
    return re.sub(r"\$\{[A-Z_]+:-([^}]*)\}", r"\1", value)


def load_compose() -> dict:
    """compose.yaml is JSON-compatible YAML (comment lines, then one JSON document), read
    with its variables at their defaults."""
    text = (REPO / "compose.yaml").read_text()
    body = "\n".join(line for line in text.splitlines() if not line.lstrip().startswith("#"))
    doc = json.loads(body)
    for svc in doc["services"].values():
        svc["command"] = [interpolate(a) for a in svc["command"]]
    return doc


@pytest.fixture(scope="module")
def compose() -> dict:
    return load_compose()


@pytest.fixture(scope="module")
def specs():
    mf = load_mission_file(REPO / MISSION)
    return plan(mf, load_scenario(mf.scenario))


def option(cmd: list[str], name: str) -> str:
    assert name in cmd, f"{name} missing from {cmd}"
    return cmd[cmd.index(name) + 1]


def test_one_service_per_host(compose, specs):
    assert set(compose["services"]) == {ROUTER, *hosts_of(specs)}
    vehicles = [v.name for v in load_scenario("lousa").vehicles]
    assert set(hosts_of(specs)) == {GROUND, *vehicles}


def test_service_commands_are_the_launchers(compose, specs):
    services = compose["services"]
    mission = option(services[ROUTER]["command"], "--mission")
    seed = int(option(services[ROUTER]["command"], "--seed"))
    out = option(services[ROUTER]["command"], "--out")
    assert mission == "lousa" and out == "/runs/lousa"
    for name, svc in services.items():
        cmd = svc["command"]
        assert cmd == role_command(MISSION, name, mission=mission, seed=seed, out=out), name
        assert svc["build"] == "."
        if name != ROUTER:  # every host reaches the router by its service name
            host, port = option(cmd, "--connect").removeprefix("tcp/").split(":")
            listen = option(services[ROUTER]["command"], "--listen")
            assert host == ROUTER and port == listen.rsplit(":", 1)[1]
            assert ROUTER in svc.get("depends_on", [])


def test_role_runs_the_nodes_the_local_launcher_runs(compose, specs):
    """Each service's role starts the nodes the local launcher starts on that host, with the
    same node arguments (only the router endpoint differs)."""
    services = compose["services"]
    mission = option(services[ROUTER]["command"], "--mission")
    seed = int(option(services[ROUTER]["command"], "--seed"))
    launched = set()
    for name in hosts_of(specs):
        cmd = services[name]["command"]
        launcher = Launcher(
            LaunchOptions(
                REPO / cmd[2],  # the mission file the service names
                role=name,
                seed=seed,
                mission=mission,
                out=Path(option(cmd, "--out")),
                connect=option(cmd, "--connect"),
            )
        )
        local = Launcher(LaunchOptions(REPO / MISSION, seed=seed, out=Path(option(cmd, "--out"))))
        for node, node_cmd in launcher.role_commands(name, option(cmd, "--connect"), mission):
            spec = next(s for s in local.specs if s.name == node)
            assert spec.host == name
            ref = local._command(spec, option(cmd, "--connect"), mission, None)
            assert node_cmd == ref
            assert option(node_cmd, "--seed") == str(seed)
            assert option(node_cmd, "--mission") == mission
            launched.add(node)
    assert launched == {s.name for s in specs}  # every node runs on exactly one host


def test_networks_separate_air_and_ground(compose):
    services = compose["services"]
    assert set(services[ROUTER]["networks"]) == {"ground", "air"}
    assert services[GROUND]["networks"] == ["ground"]
    for name, svc in services.items():
        if name not in (ROUTER, GROUND):
            assert svc["networks"] == ["air"]  # a UAV reaches the ground via the router only
    assert set(compose["networks"]) == {"ground", "air"}


def test_dockerfile_installs_the_package():
    text = (REPO / "Dockerfile").read_text()
    assert text.startswith("#") and "FROM python:3.11-slim" in text
    assert "pip install --no-cache-dir ." in text
    for pkg in ("blackboard", "comets_core", "aiip", "dacle", "uav_sim", "deploy"):
        assert f"COPY {pkg} ./{pkg}" in text
