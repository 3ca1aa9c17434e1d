"""``comets demo``: several blackboard nodes in one process exchanging slots for a few seconds.

Each node has its own Blackboard (a client of an in-process router), publishes a telemetry slot
``demo/<node>/state`` and control events ``demo/<node>/events``, watches ``demo/**`` and prints
what it sees. On the way it shows a refused second writer, a late joiner getting the current
state, and a node leaving. It ends by itself with exit status 0 when everything was seen.
"""

from __future__ import annotations

import argparse
import threading
import time


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("demo", help="blackboard demo: nodes exchanging slots, then exit")
    p.add_argument("--nodes", type=int, default=3, help="number of nodes (default 3)")
    p.add_argument("--duration", type=float, default=3.0, help="seconds of traffic (default 3)")
    p.add_argument("--mission", default="demo", help="mission name (blackboard key prefix)")
    p.add_argument("--quiet", action="store_true", help="only the summary")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from blackboard.core import SecondWriterError
    from blackboard.mesh import Mesh
    from blackboard.qos import Channel

    names = [f"node{i}" for i in range(max(2, args.nodes))]
    lock = threading.Lock()
    seen: dict[str, dict[str, int]] = {n: {} for n in names}

    def say(text: str) -> None:
        if not args.quiet:
            with lock:
                print(text, flush=True)

    with Mesh(args.mission) as mesh:
        print(f"router on {mesh.endpoint}; nodes: {', '.join(names)}", flush=True)
        bbs = {n: mesh.node(n) for n in names}
        for name, bb in bbs.items():

            def on_rec(rec, name=name):
                with lock:
                    seen[name][rec.key] = rec.seq
                if rec.key.endswith("/events") and name == names[0]:
                    say(f"  {name} sees {rec.key} #{rec.seq} from {rec.writer}: {rec.value}")

            bb.watch("demo/**", on_rec)
            bb.on_nodes(
                lambda ev, node, name=name: (
                    say(f"  {name}: node {node} {ev}") if node != name else None
                )
            )
        stop = threading.Event()

        def writer(name: str) -> None:
            bb, n = bbs[name], 0
            while not stop.is_set():
                n += 1
                bb.write(f"demo/{name}/state", {"n": n, "t": time.time()}, Channel.TELEMETRY)
                if n % 10 == 0:
                    bb.write(f"demo/{name}/events", {"tick": n // 10}, Channel.CONTROL)
                stop.wait(0.05)

        threads = [threading.Thread(target=writer, args=(n,), daemon=True) for n in names]
        for t in threads:
            t.start()
        time.sleep(args.duration / 2)
        try:
            bbs[names[1]].write(f"demo/{names[0]}/state", {"n": -1}, Channel.TELEMETRY)
            print("second writer NOT refused (unexpected)", flush=True)
            ok = False
        except SecondWriterError as exc:
            print(f"second writer refused: {exc}", flush=True)
            ok = True
        late = mesh.node("latecomer")
        late.replicate("demo/*/state")  # the writers' caches send the current values
        time.sleep(0.5)
        late_state = {k: late.read(f"demo/{k}/state") for k in names}
        got = sum(r is not None for r in late_state.values())
        print(f"latecomer reads the current state of {got}/{len(names)} nodes", flush=True)
        ok = ok and got == len(names)
        time.sleep(args.duration / 2)
        stop.set()
        for t in threads:
            t.join()
        mesh.nodes.pop(names[-1]).close()
        time.sleep(0.3)
        print("summary (slot: last seq seen by each node):", flush=True)
        slots = sorted({k for s in seen.values() for k in s})
        for key in slots:
            row = "  ".join(f"{n}={seen[n].get(key, '-')}" for n in names)
            print(f"  {key:24s} {row}", flush=True)
        for name in names[:-1]:
            st = bbs[name].stats()
            print(
                f"  {name}: sent {sum(st['sent'].values())}, received "
                f"{sum(st['received'].values())}, rejected {st['rejected_total']}, "
                f"nodes now {st['nodes']}",
                flush=True,
            )
        everyone = all(len(seen[n]) >= 2 * len(names) for n in names)
        ok = ok and everyone
    print("demo OK" if ok else "demo FAILED", flush=True)
    return 0 if ok else 1
