"""``comets router --listen tcp/127.0.0.1:7447``: a Zenoh router for blackboard nodes.

The Python wheel has no ``zenohd``: this is a router-mode session in a Python process. It runs
until interrupted (SIGINT/SIGTERM) or for ``--duration`` seconds.
"""

from __future__ import annotations

import argparse
import os
import threading

from deploy.stop_signals import stop_on_signals


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("router", help="run a Zenoh router for blackboard nodes")
    p.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help="listen endpoint(s) (default tcp/127.0.0.1:7447)",
    )
    p.add_argument("--connect", action="append", metavar="ENDPOINT", help="other routers")
    p.add_argument("--config", metavar="FILE", help="Zenoh json5 file overriding defaults")
    p.add_argument("--duration", type=float, default=0.0, help="stop after S seconds (0: never)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import zenoh

    from blackboard.config import build_config
    from deploy.zenoh_config import load_zenoh_config

    if args.config:
        load_zenoh_config(args.config)  # one clear line for a bad file
    listen = args.listen or ([] if args.config else ["tcp/127.0.0.1:7447"])
    conf, endpoints = build_config("router", tuple(args.connect or ()), tuple(listen), args.config)
    from deploy.node_process import _die_with_parent

    _die_with_parent()  # a launcher's router ends with its launcher
    stop = stop_on_signals()
    session = zenoh.open(conf)
    try:
        print(f"router {session.info.zid()} listening on {', '.join(endpoints)}", flush=True)
        stop.wait(args.duration if args.duration > 0 else None)
    finally:
        _close_within(session, CLOSE_TIMEOUT)
    return 0


#: seconds the router's session may take to close before the process leaves anyway
CLOSE_TIMEOUT = 5.0


def _close_within(session, timeout: float) -> None:
    """Close ``session``, but never let a close that hangs (its clients vanishing at the same
    moment, as when a launcher is killed) keep the router process alive."""
    closer = threading.Thread(target=session.close, name="router-close", daemon=True)
    closer.start()
    closer.join(timeout)
    if closer.is_alive():
        print(f"router: session close took over {timeout:.0f} s; leaving", flush=True)
        os._exit(0)
