"""``comets evaluate --runs N [--seed S]``: Monte Carlo over randomized scenarios."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "evaluate", help="Monte Carlo missions over randomized scenarios; writes metrics.json"
    )
    p.add_argument("--runs", type=int, default=10, help="number of missions (default 10)")
    p.add_argument("--seed", type=int, default=0, help="seed of the randomization")
    p.add_argument("--scenario", default="lousa", help="base scenario (name or TOML file)")
    p.add_argument("--out", type=Path, default=Path("runs/evaluate"), help="output folder")
    p.add_argument("--max-time", type=float, default=1800.0, help="mission time limit (s)")
    p.add_argument("--observe", type=float, default=60.0, help="observation stage length (s)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from deploy.evaluate import evaluate
    from uav_sim.scenario import ScenarioError

    if args.runs < 1:
        print("comets evaluate: --runs must be at least 1", file=sys.stderr)
        return 2
    bar = tqdm(total=args.runs, unit="mission", desc="evaluate")

    def on_run(i: int, outcome) -> None:
        bar.set_postfix(
            detected=f"{outcome.detected}/{outcome.fires}", false=outcome.false_confirmations
        )
        bar.update(1)

    try:
        metrics = evaluate(
            args.runs,
            args.seed,
            scenario=args.scenario,
            out=args.out,
            max_sim_time=args.max_time,
            observe_time=args.observe,
            on_run=on_run,
        )
    except (ScenarioError, ValueError, FileNotFoundError) as exc:
        print(f"comets evaluate: {exc}", file=sys.stderr)
        return 2
    finally:
        bar.close()
    print(json.dumps({k: v for k, v in metrics.items() if k != "per_run"}, indent=2))
    print(f"metrics in {args.out / 'metrics.json'}")
    return 0
