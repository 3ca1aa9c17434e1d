"""``comets certs DIR [--mission-file MISSION.toml]``: a private CA and one certificate per node.

Writes the CA, one certificate, key and password per node process of the mission (plus the
router and the launcher), the router's password dictionary and the Zenoh configuration of every
node for the secure profile (:mod:`deploy.secure`, docs/security.md). An existing CA in DIR is
kept (pass ``--new-ca`` to replace it), so certificates can be added later.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

DEFAULT_MISSION = Path(__file__).resolve().parent.parent / "missions" / "lousa.toml"


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "certs",
        help="make a private CA, node certificates and the secure Zenoh configurations",
        description="Makes (in DIR) a CA and one TLS certificate, key and password per node of "
        "a mission file, and the Zenoh configuration of the router and of every node for "
        "`comets launch --secure --certs DIR` (docs/security.md).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("folder", type=Path, metavar="DIR", help="where the files go")
    p.add_argument(
        "--mission-file", type=Path, default=DEFAULT_MISSION, help="mission whose nodes get one"
    )
    p.add_argument(
        "--host",
        action="append",
        default=[],
        help="router host name or address for the certificates' subjectAltName (repeatable; "
        "localhost and 127.0.0.1 are always in)",
    )
    p.add_argument("--listen", default="tls/0.0.0.0:7447", help="the router's mutual-TLS endpoint")
    p.add_argument(
        "--connect", default=None, help="what nodes dial (default: --listen, 0.0.0.0 → localhost)"
    )
    p.add_argument(
        "--password-listen",
        default=None,
        help="a second router endpoint for password-only users (TLS without client "
        "certificate), e.g. tls/0.0.0.0:7448",
    )
    p.add_argument(
        "--password-user",
        action="append",
        default=[],
        help="a read-only user who authenticates with a password only (repeatable)",
    )
    p.add_argument("--days", type=int, default=825, help="validity of the certificates")
    p.add_argument("--new-ca", action="store_true", help="replace an existing CA in DIR")
    p.add_argument(
        "--install-dir",
        default=None,
        help="the folder's path on the hosts, written into the Zenoh configurations "
        "(default: DIR as given, absolute)",
    )
    p.add_argument("--json", action="store_true", help="print what was written as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from deploy import certs, secure
    from deploy.errors import UsageError
    from deploy.mission_file import MissionFileError, load_mission_file
    from deploy.plan import plan
    from uav_sim.scenario import ScenarioError, load_scenario

    if args.days < 1:
        raise UsageError("--days must be at least 1")
    if args.password_user and not args.password_listen:
        raise UsageError("--password-user needs --password-listen (their router endpoint)")
    for e in [args.listen, args.connect, args.password_listen]:
        if e is not None and not e.startswith("tls/"):
            raise UsageError(f"endpoints of the secure profile are tls/HOST:PORT, got {e!r}")
    try:
        mf = load_mission_file(args.mission_file)
        specs = plan(mf, load_scenario(mf.scenario))
    except (MissionFileError, ScenarioError) as exc:
        raise UsageError(str(exc)) from None
    if args.folder.exists() and not args.folder.is_dir():
        raise UsageError(f"{args.folder} exists and is not a folder")
    names = secure.principal_names(specs) + list(args.password_user)
    try:
        made = certs.make_certificates(
            args.folder, names, hosts=args.host, days=args.days, new_ca=args.new_ca or None
        )
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    configs = secure.write_profile(
        args.folder,
        specs,
        router_listen=[args.listen],
        connect=None if args.connect is None else [args.connect],
        password_listen=[args.password_listen] if args.password_listen else [],
        password_users=args.password_user,
        install_dir=args.install_dir,
    )
    out = {
        "folder": str(args.folder),
        "ca": str(certs.ca_certificate(args.folder)),
        "certificates": {f.name: str(f.certificate) for f in made},
        "configs": [str(c) for c in configs],
    }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(
            f"CA and {len(made)} certificates in {args.folder}/ "
            f"({', '.join(f.name for f in made)}); Zenoh configurations: "
            f"{', '.join(c.name for c in configs)}",
            file=sys.stderr,
        )
    return 0
