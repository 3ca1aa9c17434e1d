"""``comets bench [GROUP…] [--quick] [--json FILE]``: side-by-side benchmarks."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("bench", help="run benchmarks against their baselines")
    p.add_argument("groups", nargs="*", metavar="GROUP", help="groups to run (default: all)")
    p.add_argument("--quick", action="store_true", help="shorter runs (well under a minute each)")
    p.add_argument("--json", type=Path, metavar="FILE", help="also write the rows as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from benchmarks import harness

    groups = args.groups or harness.available_groups()
    try:
        rows = harness.run_groups(groups, quick=args.quick)
    except ValueError as exc:
        print(f"comets bench: {exc}", file=sys.stderr)
        return 2
    print(harness.format_table(rows))
    if args.json:
        args.json.write_text(harness.rows_to_json(rows) + "\n")
    return 0
