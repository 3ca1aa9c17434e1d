"""The ``comets`` command.

Each subcommand lives in its own module under :mod:`deploy.commands` and exposes
``register(subparsers)``, which adds its parser and sets ``func`` (a callable taking the parsed
arguments and returning an exit code). New commands need no edit here: the modules are found by
name, in alphabetical order.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import pkgutil
import re
import signal
import sys
from collections.abc import Sequence
from importlib import metadata

from deploy import commands, glibc_malloc
from deploy.errors import EXIT_FAILURE, CommandError


class DefaultsHelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows ``(default: X)`` after every option that has a default its help does not give.

    Options whose default is ``None`` or ``False`` (flags) are left alone: their help says
    what happens when they are not given.
    """

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if "%(default)" in text or "default" in text.lower():
            return text
        if action.default in (None, False, argparse.SUPPRESS) or action.default == []:
            return text
        if action.option_strings or action.nargs in (argparse.OPTIONAL, argparse.ZERO_OR_MORE):
            return f"{text} (default: %(default)s)"
        return text


class CometsParser(argparse.ArgumentParser):
    """Every parser of ``comets`` (subcommands too) shows its defaults in ``--help``."""

    def __init__(self, *args, **kwargs) -> None:  # noqa: ANN002, ANN003 - argparse's own
        kwargs.setdefault("formatter_class", DefaultsHelpFormatter)
        super().__init__(*args, **kwargs)


def version() -> str:
    try:
        return metadata.version("comets-ps")
    except metadata.PackageNotFoundError:  # run from a source tree that is not installed
        return "unknown"


def zenoh_message(exc: BaseException) -> str:
    """A Zenoh error as one readable line: no Rust source paths, no ``Single(...)`` wrappers."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    text = re.sub(r"\s+at /\S+?\.rs:\d+\.?$", "", text)
    return re.sub(r"Single\(([^()]*)\)", r"\1", text).rstrip(" .!") or type(exc).__name__


def build_parser() -> argparse.ArgumentParser:
    parser = CometsParser(
        prog="comets",
        description="COMETS-PS: cooperative multi-UAV perception for forest-fire detection.",
    )
    parser.add_argument("--version", action="version", version=f"comets-ps {version()}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    parser.add_argument(
        "--debug", action="store_true", help="show the traceback of an expected failure"
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=CometsParser)
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        module.register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    # SIGINT is how a mission, a launch and a soak are asked to stop and write their summary
    # (``kill -INT``, and the soak stops its launch so). A shell starts a background job
    # (``comets soak ... &``, a CI script) with SIGINT ignored, and Python then keeps it
    # ignored: restore the interrupt so that the request is heard. A terminal's Ctrl-C still
    # reaches only the foreground job.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    glibc_malloc.limit_arenas()  # before any thread of Zenoh's allocates
    glibc_malloc.trim_every()  # a long mission's freed memory goes back to the system
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    if os.environ.get("RUST_LOG"):  # Zenoh's own log, on stderr (each node's log file)
        import zenoh

        zenoh.try_init_log_from_env()
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130
    except CommandError as exc:
        if args.debug:
            raise
        print(f"comets {args.command}: {exc}", file=sys.stderr)
        return exc.exit_code
    except Exception as exc:
        # the blackboard's transport: no router, a bad endpoint, a port in use
        if args.debug or type(exc).__name__ != "ZError":
            raise
        print(f"comets {args.command}: blackboard: {zenoh_message(exc)}", file=sys.stderr)
        return EXIT_FAILURE


if __name__ == "__main__":
    sys.exit(main())
