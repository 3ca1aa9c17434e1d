"""``comets evaluate --runs N [--seed S] [--jobs J] [--json]``: Monte Carlo over randomized
scenarios (the distribution is :mod:`uav_sim.randomize`'s)."""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path

from deploy.errors import UsageError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "evaluate",
        help="Monte Carlo missions over randomized scenarios; writes metrics.json",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--runs", type=int, default=10, help="number of missions")
    p.add_argument("--seed", type=int, default=0, help="seed of the randomization")
    p.add_argument("--scenario", default="lousa", help="base scenario (name or TOML file)")
    p.add_argument("--out", type=Path, default=Path("runs/evaluate"), help="output folder")
    p.add_argument("--jobs", type=int, default=1, help="missions run in parallel processes")
    p.add_argument("--max-time", type=float, default=2400.0, help="mission time limit (s)")
    p.add_argument(
        "--observe", type=float, default=60.0, help="observation of each confirmed fire (s)"
    )
    p.add_argument("--patrol", type=float, default=1600.0, help="patrol budget (s)")
    p.add_argument("--revisit", type=float, default=800.0, help="revisit period (s)")
    p.add_argument("--keep", action="store_true", help="keep each run's summary under --out")
    p.add_argument("--json", action="store_true", help="stdout: the metrics as one JSON document")
    p.set_defaults(func=run)


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from deploy.evaluate import EvalSettings, evaluate
    from uav_sim.scenario import ScenarioError

    if args.runs < 1:
        raise UsageError("--runs must be at least 1")
    if args.jobs < 1:
        raise UsageError("--jobs must be at least 1")
    if min(args.max_time, args.observe, args.patrol, args.revisit) < 0:
        raise UsageError("--max-time, --observe, --patrol and --revisit must be >= 0")
    settings = EvalSettings(
        max_sim_time=args.max_time,
        observe_time=args.observe,
        patrol_budget=args.patrol,
        revisit_period=args.revisit,
        keep=args.keep,
    )
    # SIGTERM stops an evaluation as Ctrl-C does: its workers are terminated, and metrics.json
    # keeps the runs done (exit code 130)
    signal.signal(signal.SIGTERM, _interrupt)
    bar = tqdm(total=args.runs, unit="mission", desc="evaluate", file=sys.stderr)
    totals = {"detected": 0, "fires": 0, "false": 0}

    def on_run(i: int, outcome) -> None:
        totals["detected"] += outcome.detected
        totals["fires"] += outcome.fires
        totals["false"] += outcome.transient_false_confirmations
        bar.set_postfix(detected=f"{totals['detected']}/{totals['fires']}", false=totals["false"])
        bar.update(1)

    try:
        metrics = evaluate(
            args.runs,
            args.seed,
            scenario=args.scenario,
            out=args.out,
            settings=settings,
            jobs=args.jobs,
            on_run=on_run,
        )
    except (ScenarioError, ValueError, FileNotFoundError) as exc:
        raise UsageError(str(exc)) from None
    finally:
        bar.close()
    brief = {k: v for k, v in metrics.items() if k != "per_run"}
    if args.json:
        print(json.dumps(metrics))
        print(f"metrics in {args.out / 'metrics.json'}", file=sys.stderr)
    else:
        print(json.dumps(brief, indent=2))
        print(f"metrics in {args.out / 'metrics.json'}")
    return 0
