"""``comets mission [--scenario lousa|FILE] [--seed N] [--out DIR] [--speed X]``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "mission",
        help="run the paper's §5 mission end to end (search, confirmation, observation)",
        description="Runs the fire search → confirmation → observation mission on an embedded "
        "blackboard and writes summary.json, figures, report.html, alarms.geojson and "
        "recording.mcap to --out (default runs/<scenario>-<seed>-<time>/).",
    )
    p.add_argument("--scenario", default="lousa", help="built-in name or a scenario TOML file")
    p.add_argument("--seed", type=int, default=None, help="seed (default: the scenario's)")
    p.add_argument("--out", type=Path, default=None, help="output folder")
    p.add_argument(
        "--speed",
        type=float,
        default=None,
        help="real-time multiple (default: as fast as the consumers keep up)",
    )
    p.add_argument(
        "--realtime",
        action="store_true",
        help="free-running: the world keeps --speed x real time (default 1) whether or not "
        "the consumers keep up; default: lockstep (deterministic)",
    )
    p.add_argument("--max-time", type=float, default=1800.0, help="mission time limit (s)")
    p.add_argument(
        "--observe", type=float, default=60.0, help="observation of each confirmed fire (s)"
    )
    p.add_argument(
        "--patrol",
        type=float,
        default=None,
        help="patrol budget (s): new sweeps start until then (default: the scenario's, 0 = one)",
    )
    p.add_argument(
        "--revisit",
        type=float,
        default=None,
        help="revisit period (s) between patrol sweeps (default: the scenario's, 0 = at once)",
    )
    p.add_argument("--no-report", action="store_true", help="skip figures, videos and report")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument(
        "--listen",
        default=None,
        metavar="ENDPOINT",
        help="the embedded router's endpoint, e.g. tcp/127.0.0.1:7447 (default: a free "
        "loopback port, printed at start)",
    )
    p.add_argument(
        "--name",
        default=None,
        help="blackboard mission name (default: a fresh one, printed at start)",
    )
    p.add_argument(
        "--live",
        action="store_true",
        help="serve the live Foxglove view (WebSocket on 127.0.0.1:--live-port)",
    )
    p.add_argument("--live-port", type=int, default=8765, help="port of the live view")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from deploy.errors import RunFailure, UsageError
    from deploy.mission import Mission, MissionOptions, format_table
    from uav_sim.scenario import ScenarioError

    if args.speed is not None and not args.speed > 0:
        raise UsageError(f"--speed must be positive, got {args.speed}")
    if args.out is not None and args.out.exists() and not args.out.is_dir():
        raise UsageError(f"--out {args.out} exists and is not a folder")
    if not 0 <= args.live_port <= 65535:
        raise UsageError(f"--live-port must be 0..65535, got {args.live_port}")
    opts = MissionOptions(
        scenario=args.scenario,
        seed=args.seed,
        out=args.out,
        speed=args.speed,
        realtime=args.realtime,
        max_sim_time=args.max_time,
        observe_time=args.observe,
        patrol_budget=args.patrol,
        revisit_period=args.revisit,
        report=not args.no_report,
        progress=None if args.quiet else _say,
        listen=args.listen,
        mission=args.name,
        live_port=args.live_port if args.live else None,
    )
    try:
        mission = Mission(opts)
    except (ScenarioError, FileNotFoundError) as exc:
        raise UsageError(str(exc)) from None
    try:
        summary = mission.run()
    except KeyboardInterrupt:
        print(f"interrupted: summary.json in {mission.out}/ (end: interrupted)", file=sys.stderr)
        return 130
    except (ScenarioError, FileNotFoundError, NotADirectoryError) as exc:
        raise UsageError(str(exc)) from None
    except Exception as exc:  # noqa: BLE001 - zenoh and the live server raise plain errors
        if type(exc).__name__ == "ZError" or isinstance(exc, OSError):
            raise RunFailure(f"cannot start the blackboard or the live view: {exc}") from None
        raise
    print(format_table(summary))
    written = ["summary.json", "alarms.geojson", "recording.mcap"]
    if not args.no_report:
        written.insert(0, "report.html")
    print(f"outputs in {mission.out}/ ({', '.join(written)})")
    return 0


def _say(line: str) -> None:
    print(line, flush=True)
