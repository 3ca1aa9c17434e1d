"""``comets bb put|get|watch|nodes|stats``: look at and poke a mission blackboard.

Each subcommand opens a short-lived node (``cli-<pid>``, not announced as a mission node) as a
client of the router given by ``--connect`` (default ``tcp/127.0.0.1:7447``), or as a peer with
``--mode peer``. ``--json`` prints machine-readable output (one JSON document, or one JSON line
per record for ``watch``).
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import sys
import time
from typing import Any

DEFAULT_ROUTER = "tcp/127.0.0.1:7447"


def _common() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help=f"router/peer (default {DEFAULT_ROUTER})",
    )
    p.add_argument("--listen", action="append", metavar="ENDPOINT", help="listen endpoint(s)")
    p.add_argument("--mission", default="lousa", help="mission name (default: lousa)")
    p.add_argument(
        "--mode", choices=("client", "peer"), default="client", help="Zenoh session mode"
    )
    p.add_argument("--config", metavar="FILE", help="Zenoh json5 file overriding defaults")
    p.add_argument("--node", help="node name (default cli-<pid>, not announced)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    return p


def register(subparsers: argparse._SubParsersAction) -> None:
    common = _common()
    p = subparsers.add_parser("bb", help="read, write and watch blackboard slots")
    sub = p.add_subparsers(dest="bb_command", metavar="ACTION", required=True)

    put = sub.add_parser("put", parents=[common], help="write VALUE (JSON, else a string) to KEY")
    put.add_argument("key")
    put.add_argument("value")
    put.add_argument(
        "--channel",
        choices=("control", "telemetry", "bulk"),
        default="control",
        help="QoS channel class of the record",
    )
    put.add_argument("--linger", type=float, default=0.5, help="seconds to stay for late joiners")
    put.set_defaults(func=cmd_put)

    get = sub.add_parser("get", parents=[common], help="query current values of KEYEXPR")
    get.add_argument("keyexpr")
    get.add_argument("--timeout", type=float, default=2.0, help="s to wait for the record")
    get.set_defaults(func=cmd_get)

    watch = sub.add_parser("watch", parents=[common], help="print records of KEYEXPR as they come")
    watch.add_argument("keyexpr")
    watch.add_argument("--count", type=int, default=0, help="stop after N records")
    watch.add_argument("--duration", type=float, default=0.0, help="stop after S seconds")
    watch.set_defaults(func=cmd_watch)

    nodes = sub.add_parser("nodes", parents=[common], help="list live nodes of the mission")
    nodes.add_argument("--wait", type=float, default=0.5, help="seconds to gather membership")
    nodes.set_defaults(func=cmd_nodes)

    stats = sub.add_parser("stats", parents=[common], help="counters of every live node")
    stats.add_argument("--timeout", type=float, default=2.0, help="s to wait for the counters")
    stats.set_defaults(func=cmd_stats)


def _open(args: argparse.Namespace):
    from blackboard.core import Blackboard

    connect = args.connect or ([] if args.mode == "peer" and args.listen else [DEFAULT_ROUTER])
    node = args.node or f"cli-{os.getpid()}"
    return Blackboard.open(
        args.mission,
        node,
        mode=args.mode,
        connect=tuple(connect),
        listen=tuple(args.listen or ()),
        config_file=args.config,
        announce=args.node is not None,
    )


def _jsonable(obj: Any) -> Any:
    import numpy as np

    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (bytes, bytearray, memoryview)):
        return {"$base64": base64.b64encode(bytes(obj)).decode()}
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"{type(obj).__name__} is not JSON serializable")


def _rec_dict(rec) -> dict[str, Any]:
    return {
        "key": rec.key,
        "value": rec.value,
        "writer": rec.writer,
        "seq": rec.seq,
        "timestamp": rec.timestamp,
        "age": round(rec.age, 6),
        "channel": rec.channel.name.lower(),
    }


def _short(value: Any, limit: int = 120) -> str:
    text = json.dumps(value, default=_jsonable) if not isinstance(value, str) else repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _print_rec(rec, as_json: bool) -> None:
    if as_json:
        print(json.dumps(_rec_dict(rec), default=_jsonable), flush=True)
    else:
        print(
            f"{rec.key}  seq={rec.seq} writer={rec.writer} age={rec.age:.3f}s "
            f"[{rec.channel.name.lower()}]  {_short(rec.value)}",
            flush=True,
        )


def cmd_put(args: argparse.Namespace) -> int:
    from blackboard.core import SecondWriterError
    from blackboard.qos import Channel
    from deploy.errors import RunFailure, UsageError

    try:
        value = json.loads(args.value)
    except json.JSONDecodeError:
        value = args.value
    with _open(args) as bb:
        try:
            seq = bb.write(args.key, value, channel=Channel[args.channel.upper()])
        except SecondWriterError as exc:
            raise RunFailure(f"{args.key}: {exc}") from None
        except ValueError as exc:
            raise UsageError(f"{args.key}: {exc}") from None
        time.sleep(max(0.0, args.linger))
        if args.json:
            print(json.dumps({"key": args.key, "seq": seq, "writer": bb.node}))
        else:
            print(f"{args.key}  seq={seq} writer={bb.node}")
    return 0


def cmd_get(args: argparse.Namespace) -> int:
    with _open(args) as bb:
        recs = bb.query(args.keyexpr, timeout=args.timeout)
        if args.json:
            print(json.dumps([_rec_dict(r) for r in recs], default=_jsonable, indent=1))
        else:
            for rec in recs:
                _print_rec(rec, False)
            if not recs:
                print(f"(no slot matches {args.keyexpr!r})", file=sys.stderr)
    return 0 if recs else 1


def cmd_watch(args: argparse.Namespace) -> int:
    with _open(args) as bb:
        w = bb.watch(args.keyexpr)
        deadline = time.monotonic() + args.duration if args.duration > 0 else None
        n = 0
        while args.count <= 0 or n < args.count:
            timeout = None if deadline is None else deadline - time.monotonic()
            if timeout is not None and timeout <= 0:
                break
            rec = w.get(timeout=timeout if timeout is not None else 1.0)
            if rec is None:
                continue
            _print_rec(rec, args.json)
            n += 1
    return 0


def cmd_nodes(args: argparse.Namespace) -> int:
    with _open(args) as bb:
        time.sleep(max(0.0, args.wait))
        nodes = sorted(bb.nodes())
        if args.json:
            print(json.dumps(nodes))
        else:
            for node in nodes:
                print(node)
            if not nodes:
                # command-line tools observe without announcing themselves (unless --node)
                print(f"(no live nodes in mission {args.mission!r})", file=sys.stderr)
    return 0


def cmd_stats(args: argparse.Namespace) -> int:
    import msgpack

    with _open(args) as bb:
        out = {}
        import zenoh

        replies = bb.session.get(
            f"{bb.prefix}@bb/stats/*",
            target=zenoh.QueryTarget.ALL,
            consolidation=zenoh.ConsolidationMode.NONE,
            timeout=args.timeout,
        )
        for reply in replies:
            if reply.ok is None:
                continue
            try:
                st = msgpack.unpackb(reply.ok.payload.to_bytes(), raw=False)
                if st["node"] != bb.node:  # this short-lived CLI node is not of interest
                    out[st["node"]] = st
            except Exception as exc:  # a node answering garbage is itself worth showing
                out[str(reply.ok.key_expr).rsplit("/", 1)[-1]] = {"error": str(exc)}
        if args.json:
            print(json.dumps(out, indent=1, default=_jsonable))
        else:
            for node in sorted(out):
                st = out[node]
                if "error" in st:
                    print(f"{node}: unreadable stats ({st['error']})")
                    continue
                sent = " ".join(f"{k}={v}" for k, v in st["sent"].items())
                recv = " ".join(f"{k}={v}" for k, v in st["received"].items())
                rej = ", ".join(f"{k}={v}" for k, v in sorted(st["rejected"].items())) or "none"
                print(
                    f"{node}: sent[{sent}] batches={st.get('batches', 0)} received[{recv}] "
                    f"rejected {st['rejected_total']} "
                    f"({rej}) gaps={st['gaps']} out_of_order={st['out_of_order']} "
                    f"slots={st['slots']}"
                )
            if not out:
                print("(no node answered)", file=sys.stderr)
    return 0 if out else 1
