"""``comets replay FILE``: DACLE re-run offline on a mission recording."""

from __future__ import annotations

import argparse
import json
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
    from deploy.errors import UsageError
    from deploy.nodes import dacle_config
    from deploy.recording import RecordingError, read_metadata
    from deploy.replay import replay
    from uav_sim.scenario import ScenarioError, load_scenario
    from uav_sim.world import World

    if not args.file.is_file():
        raise UsageError(f"no such file {args.file}")
    try:
        meta = read_metadata(args.file)
    except RecordingError as exc:
        raise UsageError(str(exc)) from None
    scenario = args.scenario or meta.get("scenario_path") or meta.get("scenario")
    if scenario is None:
        raise UsageError(f"{args.file}: the recording names no scenario; pass --scenario")
    try:
        seed = int(meta.get("seed", 0))
        world = World(load_scenario(scenario), seed=seed, cameras=False)
    except (ScenarioError, FileNotFoundError, ValueError) as exc:
        raise UsageError(f"{args.file}: scenario {scenario}: {exc}") from None
    try:
        result = replay(args.file, dacle_config(world.scenario), world.dem)
    except RecordingError as exc:
        raise UsageError(str(exc)) from None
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
