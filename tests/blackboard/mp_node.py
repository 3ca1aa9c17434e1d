"""Child processes for the multi-process tests (run as a script: ``python mp_node.py ROLE ...``).

Roles: ``writer EP MISSION NODE KEY`` writes ``{"n": i}`` every 20 ms until killed;
``second EP MISSION NODE KEY`` tries to write KEY and exits 3 when refused;
``raw EP MISSION`` is a plain zenoh client sending bad and out-of-order records.
"""

from __future__ import annotations

import sys
import time

import msgpack
import zenoh

from blackboard.codec import encode
from blackboard.config import build_config
from blackboard.core import Blackboard, SecondWriterError


def writer(ep: str, mission: str, node: str, key: str) -> int:
    bb = Blackboard.open(mission, node, mode="client", connect=(ep,))
    i = 0
    while True:
        i += 1
        bb.write(key, {"n": i})
        if i == 1:
            print("ready", flush=True)
        time.sleep(0.02)


def second(ep: str, mission: str, node: str, key: str) -> int:
    with Blackboard.open(mission, node, mode="client", connect=(ep,)) as bb:
        try:
            bb.write(key, {"n": -1})
        except SecondWriterError as exc:
            print(f"refused: {exc}", flush=True)
            return 3
    print("accepted", flush=True)
    return 0


def _rec(value, seq: int, writer: str = "rawwriter", **kw) -> bytes:
    now = time.time()
    args = dict(writer=writer, incarnation=99, born=now - 5, seq=seq, timestamp=now, channel=0)
    args.update(kw)
    return encode(value=value, validate=False, **args)


def raw(ep: str, mission: str) -> int:
    conf, _ = build_config("client", (ep,), ())
    s = zenoh.open(conf)
    time.sleep(0.3)
    pre = f"comets/{mission}/"
    good = _rec({"x": 1.0}, 1)
    s.put(pre + "mp/raw", b"\x00\xff garbage \xc1")  # garbage
    s.put(pre + "mp/raw", good[:-4])  # truncated msgpack
    s.put(pre + "mp/raw", _rec({"x": float("nan")}, 2))  # NaN
    s.put(pre + "mp/raw", _rec({1: "an int map key"}, 3))  # not a blackboard value
    s.put(pre + "mp/raw", msgpack.packb({"hello": "world"}))  # not an envelope
    s.put(pre + "mp/state", _rec({"n": 10**9}, 1, writer="intruder"))  # second writer
    for seq in (1, 4, 2, 3, 6, 5):  # out of order
        s.put(pre + "mp/ooo", _rec({"seq": seq}, seq))
    time.sleep(0.5)
    s.close()
    print("sent", flush=True)
    return 0


if __name__ == "__main__":
    role, *rest = sys.argv[1:]
    sys.exit({"writer": writer, "second": second, "raw": raw}[role](*rest))
