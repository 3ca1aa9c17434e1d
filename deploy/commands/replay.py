"""``comets replay FILE``: DACLE re-run offline on a mission recording."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "replay", help="re-run DACLE on a recording.mcap and compare with the live alarms"
    )
    p.add_argument("file", type=Path, help="recording.mcap of a mission")
    p.add_argument("--scenario", default=None, help="scenario (default: the recording's)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from mcap.reader import make_reader

    from deploy.nodes import dacle_config
    from deploy.replay import replay
    from uav_sim.scenario import load_scenario
    from uav_sim.world import World

    if not args.file.is_file():
        print(f"comets replay: no such file {args.file}", file=sys.stderr)
        return 2
    scenario, seed = args.scenario, None
    with open(args.file, "rb") as f:
        for meta in make_reader(f).iter_metadata():
            if meta.name == "mission":
                scenario = (
                    scenario or meta.metadata.get("scenario_path") or meta.metadata.get("scenario")
                )
                seed = int(meta.metadata.get("seed", 0))
    if scenario is None:
        print("comets replay: the recording names no scenario; pass --scenario", file=sys.stderr)
        return 2
    world = World(load_scenario(scenario), seed=seed, cameras=False)
    try:
        result = replay(args.file, dacle_config(world.scenario), world.dem)
    except ValueError as exc:
        print(f"comets replay: {exc}", file=sys.stderr)
        return 2
    same = result.same_statuses() and result.max_position_difference() <= 0.01
    if args.json:
        out = {
            "consumed": result.consumed,
            "rejected": result.rejected,
            "same_as_live": same,
            "max_position_difference_m": result.max_position_difference(),
            "alarms": [
                {"id": a.id, "status": a.status, "p": a.p, "position": a.position.tolist()}
                for a in result.alarms
            ],
        }
        print(json.dumps(out, indent=2))
    else:
        print(f"{result.consumed} records replayed into DACLE ({result.rejected} rejected)")
        live = {a.id: a for a in result.recorded}
        for a in result.alarms:
            rec = live.get(a.id)
            diff = "" if rec is None else f"  live: {rec.status} p={rec.p:.2f}"
            pos = ", ".join(f"{x:.2f}" for x in a.position)
            print(f"alarm {a.id}: {a.status:<10} p={a.p:.2f} at {pos}{diff}")
        print("same alarms as the live run" if same else "DIFFERENT from the live run")
    return 0 if same else 1
