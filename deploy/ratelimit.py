"""Flood protection at the router (``comets launch``): per-source rate limits on the keys the
lockstep consumes, and the key families the launcher's monitor records.

Zenoh's ``downsampling`` interceptor (checked on 1.10.2) keeps, per rule and per *source face*
(each client's transport), the time of the last message it let through, and drops a message
that comes sooner than ``1 / freq``. Its state is shared by all keys a rule matches, so one
broad rule (``comets/**``) would drop a node's second key written in the same millisecond: the
rules here name one concrete key each (from the mission plan), on ingress, for puts. A raw
client flooding ``uav/marvin/firesensor`` at 180k puts/s is cut to ``freq`` puts/s at the
router, while the real vehicle (its own face, one record per lockstep step) is untouched.

A frequency filter has no burst allowance: of records written microseconds apart it passes
the first. In lockstep the simulator writes a vehicle's poses (and readings) of one step as one
burst, one sample (``Blackboard.write_many``), so they pass whole; before, 40 % of the poses
were dropped (525 of 1260 on the small mission). The launcher sets these limits in lockstep
launches only (:attr:`deploy.launch.Launcher.router_rate_limit`). Free-running, a vehicle's
records reach the router in bursts whenever its link queued them (a 64 kbit/s modem's backlog,
the end of an outage), and the filter dropped all but the first of each burst: CONTROL
records lost for good. There the readers' cheap rejection of invalid input, and with
``--secure`` the access control, stand against floods.

Floods on keys nobody subscribes to cost only the router: Zenoh forwards a put only to matching
subscribers. So the monitor records the mission's key families (:data:`RECORDED`), not ``**``:
otherwise every junk key reaches the monitor, and its congested link held back the nodes'
records (a flood of 1.8 M puts on ``junk/flood`` stalled the lockstep for good before this).
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

#: Puts per second one source may send on one consumed key (a lockstep step writes each key
#: once; the fastest runs measured here make < 20 steps/s, so 200 leaves ×10 headroom).
DEFAULT_FREQ = 200.0

#: What the launcher's monitor records and watches (every key of comets_core/keys.py and the
#: launcher's own): a put on any other key is never forwarded to it.
RECORDED = (
    "uav/*/pose",
    "uav/*/firesensor",
    "uav/*/task",
    "uav/*/cam/*/frame",
    "uav/*/cam/*/channel",
    "control/channel/*/*",
    "aiip/*/*/measures",
    "aiip/*/*/view",
    "aiip/*/*/stabilized",
    "dacle/**",
    "progress/*",
    "launch/**",
    "stats/*",
    "clock",
)


FRAMES = "uav/*/cam/*/frame"


def recorded_families(
    cameras: Iterable[tuple[str, str]] = (), on_board: Iterable[tuple[str, str]] = ()
) -> list[str]:
    """:data:`RECORDED`, but the frames of ``on_board`` cameras (their AIIP on the vehicle):
    the other ``cameras``' frame keys one by one instead of the frame family. A router forwards
    a record only to those who subscribe, so a recorder on the ground that subscribed to every
    frame would pull an on-board AIIP's frames across the air link.

    >>> recorded_families([("heliv", "ir"), ("marvin", "photo")], [("marvin", "photo")])[3]
    'uav/heliv/cam/ir/frame'
    """
    skip = set(on_board)
    if not skip:
        return list(RECORDED)
    out: list[str] = []
    for family in RECORDED:
        if family == FRAMES:
            out += [f"uav/{u}/cam/{c}/frame" for u, c in cameras if (u, c) not in skip]
        else:
            out.append(family)
    return out


def consumed_keys(specs: Iterable[Any]) -> list[str]:
    """The concrete keys the lockstep consumes, from a mission plan's node specs."""
    keys: list[str] = []
    for s in specs:
        name = s.name
        keys.append(f"progress/{name}")
        if name.startswith("sim-"):
            uav = name[4:]
            keys += [f"progress/{uav}", f"uav/{uav}/pose", f"uav/{uav}/firesensor"]
            keys.append(f"uav/{uav}/task")
        elif name.startswith("aiip-"):
            _, uav, cam = name.split("-", 2)
            keys += [f"aiip/{uav}/{cam}/measures", f"aiip/{uav}/{cam}/view"]
    return list(dict.fromkeys(keys))


def downsampling(specs: Iterable[Any], freq: float = DEFAULT_FREQ) -> list[dict[str, Any]]:
    """The router's ``downsampling`` section: one rule per consumed key, ingress puts."""
    return [
        {
            "id": "per-source-limits",
            "flows": ["ingress"],
            "messages": ["put"],
            "rules": [
                {"key_expr": f"comets/*/{k}", "freq": float(freq)} for k in consumed_keys(specs)
            ],
        }
    ]


def router_config_with_limits(
    base: str | Path, out: str | Path, specs: Sequence[Any], freq: float = DEFAULT_FREQ
) -> Path:
    """``base`` (a Zenoh json5 file) plus :func:`downsampling`, written to ``out``."""
    from deploy.zenoh_config import load_zenoh_config

    conf = load_zenoh_config(base)
    conf.insert_json5("downsampling", json.dumps(downsampling(specs, freq)))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd_text = f"// generated by comets launch from {base}: + per-source rate limits\n{conf}\n"
    out.write_text(fd_text)
    if "access_control" in str(conf) and Path(base).stat().st_mode & 0o077 == 0:
        out.chmod(0o600)  # the secure profile's router config names key and password files
    return out
