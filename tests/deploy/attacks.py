"""Attacks on a secure mission router, as a raw Zenoh client would try them.

Each function opens its own session with some (stolen, forged or missing) credentials and
either fails to connect (returns the error) or performs the attack and returns what it sent.
Only loopback endpoints; every loop is bounded.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import zenoh

from blackboard import codec
from deploy import certs, secure


def config(
    folder: Path,
    name: str,
    endpoint: str,
    *,
    certificate: bool = True,
    password: str | None = None,
    user: str | None = None,
    ca_folder: Path | None = None,
) -> zenoh.Config:
    """A client configuration with ``name``'s files of ``folder`` (or other ones)."""
    f = certs.node_files(folder, name)
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    tls: dict[str, Any] = {"root_ca_certificate": str(certs.ca_certificate(ca_folder or folder))}
    if certificate:
        tls.update(
            enable_mtls=True,
            connect_certificate=str(f.certificate),
            connect_private_key=str(f.private_key),
        )
    conf.insert_json5("transport/link/tls", json.dumps(tls))
    pw = f.password if password is None else password
    conf.insert_json5("transport/auth/usrpwd", json.dumps({"user": user or name, "password": pw}))
    return conf


def try_open(conf: zenoh.Config) -> zenoh.Session | Exception:
    try:
        return zenoh.open(conf)
    except Exception as exc:  # noqa: BLE001 - the refusal is the result
        return exc


def forged_record(writer: str, value: Any, *, seq: int = 1, born_ahead: float = 0.0) -> bytes:
    """A well-formed record envelope naming ``writer`` (a fresh incarnation)."""
    now = time.time()
    return codec.encode(
        writer=writer,
        incarnation=(1 << 62) + 12345,
        born=now + born_ahead,
        seq=seq,
        timestamp=now,
        channel=0,
        value=value,
    )


CONFIRMED = {
    "id": 99,
    "status": "confirmed",
    "p": 0.999,
    "position": [144.0, 0.0, 200.0],
    "cov": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
}


def uav_attacks(session: zenoh.Session, mission: str, *, alarm_ids: list[int]) -> list[str]:
    """What an authenticated UAV (``sim-marvin``'s credentials) tries: an alarm, another
    UAV's task and readings, ``launch/stop``, another node's infrastructure tokens, deletes of
    DACLE's slots. Returns the keys it sent to."""
    p = f"comets/{mission}/"
    sent: list[tuple[str, bytes]] = [
        ("dacle/alarms/99", forged_record("dacle", CONFIRMED, born_ahead=3600.0)),
        ("uav/heliv/task", forged_record("control", {"kind": "hold", "uav": "heliv"})),
        ("launch/stop", forged_record("monitor", {"stage": "all", "end": "forged"})),
        ("uav/heliv/firesensor", forged_record("heliv", {"garbage": True})),
        ("dacle/events", forged_record("dacle", {"event": "detected", "alarm": 99})),
    ]
    sent += [
        (f"dacle/alarms/{i}", forged_record("dacle", {**CONFIRMED, "id": i}, seq=1 << 40))
        for i in alarm_ids
    ]
    for key, data in sent:
        session.put(p + key, data)
    for i in alarm_ids:
        session.delete(p + f"dacle/alarms/{i}")
    session.delete(p + "uav/heliv/pose")
    live = session.liveliness()
    tokens = [
        live.declare_token(p + "@bb/node/dacle"),
        live.declare_token(p + "@bb/node/control"),
        live.declare_token(p + "@bb/claim/dacle/1/dacle/alarms/99"),
        live.declare_token(p + "@bb/claim/aiip-heliv-ir/1/aiip/heliv/ir/measures"),
    ]
    time.sleep(0.3)
    for t in tokens:
        t.undeclare()
    return [k for k, _ in sent]


def principal_names(specs: Any) -> list[str]:
    return secure.principal_names(specs)


def flood(endpoint: str, key: str, *, seconds: float = 10.0, cap: int = 30_000_000) -> dict:
    """Put garbage on ``key`` as fast as one raw client can, for at most ``seconds`` and
    ``cap`` puts (loopback only); returns the count and the rate reached."""
    assert endpoint.split("/", 1)[1].startswith("127."), "floods stay on loopback"
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    try:
        pub = session.declare_publisher(key)
        payload, n, t0 = b"\x93\x01garbage", 0, time.monotonic()
        while n < cap and time.monotonic() - t0 < seconds:
            for _ in range(1000):
                pub.put(payload)
            n += 1000
        dt = time.monotonic() - t0
    finally:
        session.close()
    return {"key": key, "puts": n, "seconds": round(dt, 2), "rate": round(n / dt)}
