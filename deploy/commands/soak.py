"""``comets soak MISSION.toml --minutes 30 --out DIR``: one long launch, memory and queues sampled.

See :mod:`deploy.soak` and docs/deploy.md ("Soak").
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "soak",
        help="run one long launched mission, sampling every node's RSS and queue counters",
        description="Launches MISSION.toml so that it never ends by itself, samples every "
        "process's resident memory and every node's blackboard counters every --every s for "
        "--minutes after its warm-up, then stops the launch and writes OUT/soak.jsonl and "
        "OUT/soak.json (growth of RSS after the warm-up, per process). The warm-up lasts, "
        "unless --warmup gives it, until the mission observes (its last stage) and no node's "
        "count of keys held (slots) has changed for --settle s since.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("mission_file", type=Path, metavar="MISSION.toml")
    p.add_argument("--minutes", type=float, default=30.0, help="how long, after the warm-up")
    p.add_argument("--every", type=float, default=10.0, help="s between samples")
    p.add_argument("--speed", type=float, default=4.0, help="mission time per wall second")
    p.add_argument(
        "--warmup", type=float, default=None, help="s of warm-up (default: until slots settle)"
    )
    p.add_argument("--settle", type=float, default=120.0, help="s without a slot change")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--json", action="store_true", help="print soak.json on stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from deploy.errors import RunFailure, UsageError
    from deploy.soak import run_soak

    if not args.minutes > 0 or not args.every > 0 or not args.speed > 0 or not args.settle > 0:
        raise UsageError("--minutes, --every, --speed and --settle must be positive")
    if args.warmup is not None and not args.warmup >= 0:
        raise UsageError("--warmup must be zero or more seconds")
    if not args.mission_file.is_file():
        raise UsageError(f"no mission file {args.mission_file}")
    from deploy.mission_file import MissionFileError, load_mission_file

    try:  # the launch would refuse it too, but only after the soak's copy choked on it
        load_mission_file(args.mission_file)
    except MissionFileError as exc:
        raise UsageError(str(exc)) from None
    say = None if args.json else (lambda s: print(s, file=sys.stderr))
    result = run_soak(
        args.mission_file,
        args.out,
        minutes=args.minutes,
        every=args.every,
        speed=args.speed,
        warmup=args.warmup,
        settle=args.settle,
        say=say,
    )
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        how = "" if result["warmup_settled"] else " (slots never settled: the longest warm-up)"
        if result["warmup_s"] is not None:
            print(f"warm-up: {result['warmup_s']:.0f} s{how}", file=sys.stderr)
        for name, g in result["processes"].items():
            print(
                f"{name:>20}: {g['rss_after_warmup_mib']:7.1f} MiB after warm-up, "
                f"{g['rss_end_mib']:7.1f} at the end (peak {g['rss_peak_mib']:.1f}), "
                f"{g['growth_pct']:+.1f} %",
                file=sys.stderr,
            )
    if result["interrupted"]:
        print(f"comets soak: interrupted; what was measured is in {args.out}/", file=sys.stderr)
        return 130
    if result["ended_early"]:
        raise RunFailure(f"the launch ended before the soak did (see {args.out}/run/)")
    return 0
