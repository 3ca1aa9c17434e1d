"""``comets bench [GROUP…] [--quick] [--json] [--out FILE]``: side-by-side benchmarks."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("bench", help="run benchmarks against their baselines")
    p.add_argument("groups", nargs="*", metavar="GROUP", help="groups to run (default: all)")
    p.add_argument("--quick", action="store_true", help="shorter runs (well under a minute each)")
    p.add_argument(
        "--json",
        action="store_true",
        help="print the rows as one JSON document on stdout (the table goes to stderr)",
    )
    p.add_argument("--out", type=Path, metavar="FILE", default=None, help="also write them there")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from benchmarks import harness
    from deploy.errors import UsageError

    groups = args.groups or harness.available_groups()
    try:
        rows = harness.run_groups(groups, quick=args.quick)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    print(harness.format_table(rows), file=sys.stderr if args.json else sys.stdout)
    text = harness.rows_to_json(rows)
    if args.json:
        print(text)
    if args.out:
        args.out.write_text(text + "\n")
    return 0
