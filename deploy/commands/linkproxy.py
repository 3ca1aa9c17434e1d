"""``comets linkproxy --to ENDPOINT [--listen HOST:PORT] [--rate R] [--delay S] ...``.

Runs one emulated link (:mod:`deploy.linkproxy`) until SIGINT/SIGTERM or ``--duration``.
While it runs it takes commands on standard input, one per line::

    set rate_bps=32000 delay_s=0.2 jitter_s=0.05 outage_mode=reset
    down [hold|reset]        up
    partition HOST...        heal
    stats
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from typing import Any

from deploy.errors import UsageError
from deploy.stop_signals import stop_on_signals

_SUFFIX = {"k": 1e3, "m": 1e6, "g": 1e9}


def parse_rate(text: str) -> float:
    """``64k``, ``2M``, ``64000`` (bits/s) → bits/s; :class:`UsageError` otherwise."""
    t = text.strip().lower().removesuffix("bit/s").removesuffix("bps")
    mult = _SUFFIX.get(t[-1:], 1.0)
    if t[-1:] in _SUFFIX:
        t = t[:-1]
    try:
        value = float(t) * mult
    except ValueError:
        raise UsageError(f"--rate: not a rate in bits/s: {text!r} (e.g. 64k, 2M)") from None
    if not value > 0:
        raise UsageError(f"--rate must be positive, got {text!r}")
    return value


def parse_window(text: str) -> tuple[float, float]:
    """``START-END`` in seconds → ``(start, end)``."""
    try:
        a, b = (float(x) for x in text.split("-", 1))
    except ValueError:
        raise UsageError(f"--outage: expected START-END in seconds, got {text!r}") from None
    if not 0 <= a < b:
        raise UsageError(f"--outage: need 0 <= START < END, got {text!r}")
    return a, b


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "linkproxy",
        help="emulate a degraded link: a TCP proxy in front of the Zenoh router",
        description="A TCP proxy between Zenoh endpoints and the router that applies a rate "
        "(token bucket), one-way delay and jitter (no reordering), outages (a schedule or "
        "random; connections held or reset) and host partitions, all changeable while it "
        "runs through commands on stdin (docs/deploy.md, 'Links').",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--to", required=True, help="the router: tcp/HOST:PORT")
    p.add_argument("--listen", default="127.0.0.1:0", help="HOST:PORT to listen on (0: free)")
    p.add_argument("--rate", default=None, help="bits/s (64k, 2M); default unlimited")
    p.add_argument("--delay", type=float, default=0.0, help="one-way delay (s)")
    p.add_argument("--jitter", type=float, default=0.0, help="extra delay, uniform 0..J (s)")
    p.add_argument(
        "--outage",
        action="append",
        default=[],
        metavar="START-END",
        help="an outage, seconds after start (repeatable)",
    )
    p.add_argument("--mean-up", type=float, default=None, help="random outages: mean up time (s)")
    p.add_argument("--mean-down", type=float, default=None, help="random outages: mean down (s)")
    p.add_argument(
        "--outage-mode",
        choices=("hold", "reset"),
        default="hold",
        help="during an outage: hold the connection (stall it) or reset it",
    )
    p.add_argument("--speed", type=float, default=1.0, help="scale: rates x S, times / S")
    p.add_argument("--seed", type=int, default=0, help="seed of jitter and random outages")
    p.add_argument("--duration", type=float, default=None, help="stop after S seconds")
    p.add_argument("--json", action="store_true", help="final stats as JSON on stdout")
    p.set_defaults(func=run)


def _command(proxy: Any, line: str) -> str:
    """Apply one stdin command; returns what to say (stderr)."""
    words = line.split()
    if not words:
        return ""
    verb, rest = words[0], words[1:]
    if verb == "set":
        changes: dict[str, Any] = {}
        for item in rest:
            key, _, value = item.partition("=")
            if key == "outage_mode":
                changes[key] = value
            elif key in ("rate_bps", "delay_s", "jitter_s"):
                changes[key] = None if value in ("none", "") else float(value)
            else:
                return f"unknown parameter {key!r} (rate_bps, delay_s, jitter_s, outage_mode)"
        proxy.set(**changes)
        return f"set {changes}"
    if verb == "down":
        proxy.down(rest[0] if rest else None)
        return "down"
    if verb == "up":
        proxy.up()
        return "up"
    if verb == "partition":
        proxy.partition(rest)
        return f"partition {rest}"
    if verb == "heal":
        proxy.heal()
        return "healed"
    if verb == "stats":
        return json.dumps(proxy.stats())
    return f"unknown command {verb!r} (set, down, up, partition, heal, stats)"


def run(args: argparse.Namespace) -> int:
    from deploy.linkproxy import LinkParams, LinkProxy, RandomOutages, parse_endpoint

    if not args.speed > 0:
        raise UsageError("--speed must be positive")
    if (args.mean_up is None) != (args.mean_down is None):
        raise UsageError("--mean-up and --mean-down go together")
    try:
        upstream = parse_endpoint(args.to)
        listen = parse_endpoint(args.listen)
        params = LinkParams(
            rate_bps=None if args.rate is None else parse_rate(args.rate),
            delay_s=args.delay,
            jitter_s=args.jitter,
            outage_mode=args.outage_mode,
        ).scaled(args.speed)
        schedule = [(a / args.speed, b / args.speed) for a, b in map(parse_window, args.outage)]
        rnd = None
        if args.mean_up is not None:
            rnd = RandomOutages(args.mean_up / args.speed, args.mean_down / args.speed, args.seed)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    proxy = LinkProxy(
        upstream, params, listen=listen, schedule=schedule, random_outages=rnd, seed=args.seed
    )
    try:
        proxy.start()
    except OSError as exc:
        raise UsageError(f"--listen {args.listen}: {exc}") from None
    stop = stop_on_signals()  # before it says it runs: a signal from then on stops it in order
    print(f"linkproxy: {proxy.endpoint} -> tcp/{upstream[0]}:{upstream[1]}", file=sys.stderr)

    def read_commands() -> None:
        for line in sys.stdin:
            try:
                said = _command(proxy, line)
            except (ValueError, TypeError) as exc:
                said = f"bad command: {exc}"
            if said:
                print(f"linkproxy: {said}", file=sys.stderr)

    threading.Thread(target=read_commands, daemon=True).start()
    end = None if args.duration is None else time.monotonic() + args.duration
    while not stop.wait(0.2):
        if end is not None and time.monotonic() >= end:
            break
    stats = proxy.stats()
    proxy.close()
    if args.json:
        print(json.dumps(stats))
    else:
        print(f"linkproxy: {json.dumps(stats)}", file=sys.stderr)
    return 0
