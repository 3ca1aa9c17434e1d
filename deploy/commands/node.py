"""``comets node KIND``: run one mission node in this process (what ``comets launch`` starts).

KIND is ``sim-<uav>`` (a vehicle: its blackboard node ``<uav>`` plus its simulator node),
``aiip-<uav>-<cam>``, ``dacle`` or ``control``. The node stops cleanly on SIGINT/SIGTERM or
when the launcher writes ``launch/stop``; it logs to stderr.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from deploy.errors import UsageError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "node",
        help="run one mission node (vehicle, AIIP, DACLE or control centre) in this process",
        description="Runs one node of a mission on the blackboard, connected to the mission "
        "router: sim-<uav>, aiip-<uav>-<cam>, dacle or control (see docs/deploy.md).",
    )
    p.add_argument("kind", metavar="KIND", help="sim-<uav> | aiip-<uav>-<cam> | dacle | control")
    p.add_argument("--scenario", default="lousa", help="built-in name or a scenario TOML file")
    p.add_argument("--seed", type=int, default=None, help="seed (default: the scenario's)")
    p.add_argument("--mission", default="lousa", help="mission name (blackboard key prefix)")
    p.add_argument("--connect", default=None, help="router endpoint, e.g. tcp/10.77.0.1:7447")
    p.add_argument("--listen", default=None, help="listen endpoint (peer mode)")
    p.add_argument("--config", default=None, help="Zenoh json5 configuration (deploy/zenoh/)")
    p.add_argument(
        "--local-router",
        default=None,
        metavar="ENDPOINT",
        help="vehicles: open the on-board router on ENDPOINT (connected to --connect); the "
        "vehicle's nodes and on-board AIIPs reach the mission through it",
    )
    p.add_argument("--out", type=Path, default=None, help="run folder (DACLE state goes here)")
    p.add_argument("--speed", type=float, default=None, help="vehicles: real-time multiple")
    p.add_argument("--step", type=float, default=1.0, help="vehicles: simulated s per step")
    p.add_argument(
        "--realtime", action="store_true", help="free-running: no lockstep (docs/deploy.md)"
    )
    p.add_argument("--clock", action="store_true", help="vehicles: this one writes the clock")
    p.add_argument(
        "--observe-time",
        type=float,
        default=None,
        metavar="S",
        help="control: s each confirmed fire is orbited (the mission's observe_time; default: 60)",
    )
    p.add_argument(
        "--on-board",
        action="append",
        default=[],
        metavar="CAM",
        help="vehicles, free-running: CAM's AIIP runs on board, so its frames cross no radio "
        "link and get no adaptive image channel (repeat for each such camera)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from deploy.node_process import NodeOptions, run_node
    from uav_sim.scenario import ScenarioError

    if args.speed is not None and not args.speed > 0:
        raise UsageError("--speed must be positive")
    if args.observe_time is not None and not args.observe_time > 0:
        raise UsageError("--observe-time must be positive")
    if args.connect is None and args.config is None:
        raise UsageError("give --connect (the router) or a --config file")
    if logging.getLogger().level > logging.INFO:
        logging.getLogger().setLevel(logging.INFO)  # node logs are the launcher's log files
    opts = NodeOptions(
        kind=args.kind,
        scenario=args.scenario,
        seed=args.seed,
        mission=args.mission,
        connect=args.connect,
        listen=args.listen,
        config=args.config,
        out=args.out,
        speed=args.speed,
        step=args.step,
        clock=args.clock,
        realtime=args.realtime,
        local_router=args.local_router,
        on_board=tuple(args.on_board),
        observe_time=args.observe_time,
    )
    try:
        return run_node(opts)
    except (ScenarioError, ValueError, FileNotFoundError) as exc:
        raise UsageError(str(exc)) from exc
