"""``comets launch MISSION.toml [--hosts local|netns] [--seed N] [--out DIR]``."""

from __future__ import annotations

import argparse
import signal
from pathlib import Path

from deploy.errors import RunFailure, UsageError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "launch",
        help="run a mission file with every node its own process (optionally one network "
        "namespace per host)",
        description="Starts the Zenoh router, a monitor and every node of the mission "
        "(vehicles, AIIPs, DACLE, control centre) as its own process, logs per node in "
        "OUT/logs/, and writes the same summary.json and report as `comets mission`. "
        "--role runs one host's part of a multi-host deployment instead (docs/deploy.md).",
    )
    p.add_argument("mission_file", type=Path, metavar="MISSION.toml")
    p.add_argument(
        "--hosts",
        choices=("local", "netns"),
        default="local",
        help="local: processes on this host; netns: each UAV and the ground station in its "
        "own network namespace (root)",
    )
    p.add_argument("--seed", type=int, default=None, help="seed (default: file, then scenario)")
    p.add_argument("--out", type=Path, default=None, help="output folder")
    p.add_argument("--speed", type=float, default=None, help="real-time multiple")
    p.add_argument(
        "--realtime",
        action="store_true",
        help="free-running: the world keeps --speed x real time (default 1) whether or not "
        "the nodes keep up; default: lockstep (deterministic)",
    )
    p.add_argument(
        "--faults",
        default=None,
        metavar="PROFILE",
        help="links and faults for every UAV: wifi, degraded-wifi, radio-modem-64k, blackouts, "
        "kill-dacle, kill-aiip, kill-router, partition (docs/deploy.md, 'Links')",
    )
    p.add_argument(
        "--role",
        default=None,
        help="run only one host's part: router (router + monitor, writes the outputs), "
        "ground, or a vehicle name",
    )
    p.add_argument("--mission", default=None, help="blackboard mission name (--role: required)")
    p.add_argument("--connect", default=None, help="--role ground|<uav>: the router endpoint")
    p.add_argument("--listen", default=None, help="the router's listen endpoint")
    p.add_argument(
        "--link-delay", type=float, default=None, help="netns: air-link one-way delay (ms)"
    )
    p.add_argument("--link-rate", type=float, default=None, help="netns: air-link rate (Mbit/s)")
    p.add_argument("--join-timeout", type=float, default=180.0, help="s to wait for the nodes")
    p.add_argument("--no-report", action="store_true", help="skip figures, videos and report")
    p.add_argument(
        "--live",
        action="store_true",
        help="serve the live Foxglove view (WebSocket on 127.0.0.1:--live-port)",
    )
    p.add_argument("--live-port", type=int, default=8765, help="port of the live view")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument(
        "--rate-limit",
        type=float,
        default=200.0,
        help="puts/s the router lets one source send on each key the lockstep consumes "
        "(Zenoh downsampling; 0: no limit; not with --realtime, whose links deliver bursts)",
    )
    p.add_argument(
        "--stall-timeout",
        type=float,
        default=120.0,
        help="s of wall time without lockstep progress after which the mission ends, naming "
        "the node and the records it waits for",
    )
    p.add_argument(
        "--secure",
        action="store_true",
        help="the secure profile: TLS on every link, mutual TLS, passwords and access control "
        "(docs/security.md)",
    )
    p.add_argument(
        "--certs",
        type=Path,
        default=None,
        help="--secure: the folder made by `comets certs` (default: a fresh CA in OUT/certs; "
        "--role needs it)",
    )
    p.set_defaults(func=run)


def _interrupt(_signum: int, _frame: object) -> None:
    raise KeyboardInterrupt


def run(args: argparse.Namespace) -> int:
    from deploy.launch import NODE_LOST, Launcher, LaunchOptions
    from deploy.mission_file import MissionFileError
    from deploy.mission_summary import format_table
    from deploy.netns import NetnsError
    from uav_sim.scenario import ScenarioError

    if args.speed is not None and not args.speed > 0:
        raise UsageError("--speed must be positive")
    signal.signal(signal.SIGTERM, _interrupt)  # a terminated launcher stops its nodes first
    opts = LaunchOptions(
        mission_file=args.mission_file,
        hosts=args.hosts,
        role=args.role,
        seed=args.seed,
        out=args.out,
        speed=args.speed,
        realtime=args.realtime,
        faults=args.faults,
        mission=args.mission,
        connect=args.connect,
        listen=args.listen,
        join_timeout=args.join_timeout,
        link_delay_ms=args.link_delay,
        link_rate_mbit=args.link_rate,
        report=not args.no_report,
        progress=None if args.quiet else print,
        secure=args.secure,
        stall_timeout=args.stall_timeout,
        rate_limit=args.rate_limit,
        certs=args.certs,
        live_port=args.live_port if args.live else None,
    )
    try:
        launcher = Launcher(opts)
        if args.role is not None and args.role != "router":
            return launcher.run_role()
        summary = launcher.run()
    except (MissionFileError, ScenarioError, NetnsError, ValueError, RuntimeError) as exc:
        raise UsageError(str(exc)) from exc
    print(format_table(summary))
    outputs = ("summary.json", "report.html", "alarms.geojson", "recording.mcap", "logs")
    written = [n + "/" * (n == "logs") for n in outputs if (launcher.out / n).exists()]
    print(f"outputs in {launcher.out}/ ({', '.join(written)})")  # --no-report: no report.html
    end = str(summary.get("end"))
    if end == NODE_LOST or end.startswith("stalled"):
        raise RunFailure(f"{end} before the end (see {launcher.out}/logs/)")
    return 0
