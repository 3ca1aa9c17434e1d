"""The command line of each node process (``comets node ...``) and of each host's part of a
multi-host deployment (``comets launch ... --role ...``), with the Zenoh configuration each
kind of host uses (``deploy/zenoh/``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from deploy.plan import GROUND, ROUTER, NodeSpec

ZENOH_DIR = Path(__file__).resolve().parent / "zenoh"
ROUTER_CONFIG = ZENOH_DIR / "router.json5"
GROUND_CONFIG = ZENOH_DIR / "ground-peer.json5"
UAV_CONFIG = ZENOH_DIR / "uav-client.json5"
UAV_ROUTER_CONFIG = ZENOH_DIR / "uav-router.json5"
DEFAULT_PORT = 7447


def router_command(config: str | Path, listen: list[str]) -> list[str]:
    """``comets router`` with its Zenoh configuration, listening on ``listen``."""
    cmd = ["comets", "router", "--config", str(config)]
    for endpoint in listen:
        cmd += ["--listen", endpoint]
    return cmd


def config_for(spec: NodeSpec) -> Path:
    """The Zenoh configuration of a node: vehicles are clients, the ground station peers."""
    return GROUND_CONFIG if spec.host == GROUND else UAV_CONFIG


def node_command(
    spec: NodeSpec,
    *,
    scenario: str,
    seed: int,
    mission: str,
    connect: str,
    out: str | Path | None = None,
    speed: float | None = None,
    step: float = 1.0,
    listen: str | None = None,
    config: str | Path | None = None,
    realtime: bool = False,
    local_router: str | None = None,
    on_board: Sequence[str] = (),
    observe_time: float | None = None,
) -> list[str]:
    """``comets node ...`` for one node (what the launcher runs; ``realtime``: free-running,
    every node gets ``--realtime``; ``local_router``: a vehicle opens its on-board router
    there, connected to ``connect``; ``on_board``: a vehicle's cameras whose AIIP runs on
    board; ``observe_time``: the control centre's observation round, s per fire)."""
    cmd = ["comets", "node", spec.name, "--scenario", str(scenario), "--seed", str(seed)]
    cmd += ["--mission", mission, "--connect", connect]
    cmd += ["--config", str(config if config is not None else config_for(spec))]
    if listen:
        cmd += ["--listen", listen]
    if local_router and spec.is_vehicle:
        cmd += ["--local-router", local_router]
    if out is not None and spec.name == "dacle":
        cmd += ["--out", str(out)]
    if realtime:
        cmd.append("--realtime")
    if observe_time is not None and spec.name == "control":
        cmd += ["--observe-time", repr(float(observe_time))]
    if spec.is_vehicle:
        if speed is not None:
            cmd += ["--speed", repr(float(speed))]
        cmd += ["--step", repr(float(step))]
        if spec.clock:
            cmd.append("--clock")
        if realtime:  # free-running only: the lockstep sends frames without a channel
            for cam in on_board:
                cmd += ["--on-board", cam]
    return cmd


def role_command(
    mission_path: str,
    role: str,
    *,
    mission: str,
    seed: int,
    connect: str = f"tcp/router:{DEFAULT_PORT}",
    listen: str = f"tcp/0.0.0.0:{DEFAULT_PORT}",
    out: str = "/runs",
) -> list[str]:
    """``comets launch MISSION --role ROLE ...``: one host's part of a multi-host deployment
    (the command of its compose service, docs/deploy.md)."""
    cmd = ["comets", "launch", mission_path, "--role", role, "--mission", mission]
    cmd += ["--seed", str(seed), "--out", out]
    cmd += ["--listen", listen] if role == ROUTER else ["--connect", connect]
    return cmd
