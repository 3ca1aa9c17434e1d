"""The secure deployment profile: TLS on every link, mutual TLS, passwords and access control.

Built on Zenoh's own mechanisms (checked on eclipse-zenoh 1.10.2, docs/security.md):

- **TLS everywhere.** The router listens on ``tls/`` endpoints only and whitelists the ``tls``
  protocol (``transport.link.protocols``), so plain TCP to it fails the handshake.
- **Mutual TLS.** Every node process (vehicles, AIIPs, DACLE, control centre, the launcher's
  monitor) is a *client* of the router with its own certificate from the mission's private CA
  (:mod:`deploy.certs`); the router requires it (``enable_mtls``) and refuses a certificate
  from another CA. All nodes are clients, so every sample crosses the router, where the
  access control is: no peer-to-peer link bypasses it.
- **User/password** (``transport.auth.usrpwd``): required on every session by the router's
  dictionary. Where a certificate cannot be used (a read-only observer, a device without a
  certificate store), a second router endpoint ``tls/...#enable_mtls=false`` takes
  server-authenticated TLS plus the password alone; such a user can read, never write.
- **Access control** (``access_control``, default deny): each node may put, delete, reply and
  declare liveliness tokens only on its own keys. A vehicle writes ``uav/<uav>/…`` (not its
  task), an AIIP ``aiip/<uav>/<cam>/…``, DACLE ``dacle/…``, the control centre the tasks, the
  launcher ``launch/stop``; each node its own ``progress/``, ``stats/`` and blackboard
  infrastructure tokens (``@bb/node/<node>``, ``@bb/claim/<node>/…``, ``@bb/id/<node>/…``)
  and heads (``@bb/heads/<node>``),
  which also keeps anyone from squatting another node's claim or faking its liveliness. A
  denied message is dropped at the router (the sender sees no error). Subjects are the
  certificate's common name *and* the user name, so a stolen password without the certificate
  (or the reverse) writes nothing.

:func:`write_profile` writes the Zenoh json5 files for a mission plan into a certificate folder:
``router.json5`` and ``<node>.json5`` per node process (``comets certs``, ``comets launch
--secure``). Paths inside them are absolute (``install_dir`` when the folder is to be copied
to the same place on every host).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from deploy import certs

#: The blackboard node of ``comets launch``'s monitor (writes ``launch/stop``) and its cert.
LAUNCHER = "launcher"
MONITOR_BOARD = "monitor"
ROUTER = "router"
PREFIX = "comets/*/"  # every mission: certificates outlive one run's mission name
ALL_MESSAGES = (
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "reply",
    "declare_queryable",
    "liveliness_token",
    "liveliness_query",
    "declare_liveliness_subscriber",
)
READ_MESSAGES = (
    "declare_subscriber",
    "query",
    "declare_queryable",
    "liveliness_query",
    "declare_liveliness_subscriber",
)
WRITE_MESSAGES = ("put", "delete", "reply", "liveliness_token")


@dataclass(frozen=True)
class Principal:
    """One authenticated process: its certificate/user name, the blackboard nodes it opens
    and the slot keys (relative, key expressions) those nodes write."""

    name: str
    boards: tuple[str, ...]
    writes: tuple[str, ...]
    certificate: bool = True  # False: password only (read-only, see module docstring)


def principals(specs: Iterable[Any]) -> list[Principal]:
    """The principals of a mission plan (:func:`deploy.launch.plan`'s node specs), plus the
    launcher. Keys follow :mod:`comets_core.keys` and :mod:`comets_core.lockstep`."""
    out = [Principal(LAUNCHER, (MONITOR_BOARD,), ("launch/stop",))]
    for s in specs:
        name = s.name
        if name.startswith("sim-"):
            uav = name[4:]
            w = [f"uav/{uav}/pose", f"uav/{uav}/firesensor", f"uav/{uav}/cam/**"]
            w += [f"launch/stopped/{name}"]
            if getattr(s, "clock", False):
                w.append("clock")
            boards: tuple[str, ...] = (uav, name)
        elif name.startswith("aiip-"):
            _, uav, cam = name.split("-", 2)
            w, boards = [f"aiip/{uav}/{cam}/**"], (name,)
        elif name == "dacle":
            w, boards = ["dacle/**"], (name,)
        elif name == "control":
            w, boards = ["uav/*/task", "control/channel/*/*"], (name,)
        else:
            raise ValueError(f"no access rules for node {name!r}")
        for b in boards:
            w += [f"progress/{b}", f"stats/{b}"]
        out.append(Principal(name, boards, tuple(w)))
    return out


def _own_keys(p: Principal) -> list[str]:
    """Zenoh key expressions ``p`` may write: its slots, their AdvancedPublisher side keys
    (``<key>/@adv/...``: cache queryable, liveliness, heartbeat), its infrastructure tokens
    and heads."""
    keys: list[str] = []
    for k in p.writes:
        keys += [PREFIX + k, f"{PREFIX}{k}/@adv/**"]
    for b in p.boards:
        keys += [
            f"{PREFIX}@bb/node/{b}",
            f"{PREFIX}@bb/claim/{b}/**",
            f"{PREFIX}@bb/id/{b}/**",
            f"{PREFIX}@bb/stats/{b}",
            f"{PREFIX}@bb/heads/{b}",
        ]
    return keys


#: Everything a reader needs: slots, blackboard infrastructure, AdvancedSubscriber tokens.
_READ_KEYS = ["comets/**", "comets/*/@bb/**", "comets/**/@adv/**"]


def access_control(people: Sequence[Principal]) -> dict[str, Any]:
    """The router's ``access_control`` section for ``people`` (default deny)."""
    rules: list[dict[str, Any]] = [
        {
            "id": "deliver",  # the router passes on whatever it admitted
            "messages": list(ALL_MESSAGES),
            "flows": ["egress"],
            "permission": "allow",
            "key_exprs": _READ_KEYS,
        },
        {
            "id": "read",
            "messages": list(READ_MESSAGES),
            "flows": ["ingress"],
            "permission": "allow",
            "key_exprs": _READ_KEYS,
        },
        {
            "id": "subscriber-tokens",  # AdvancedSubscriber's own liveliness
            "messages": ["liveliness_token"],
            "flows": ["ingress"],
            "permission": "allow",
            "key_exprs": ["comets/**/@adv/sub/**"],
        },
    ]
    subjects: list[dict[str, Any]] = [{"id": "authenticated"}]  # empty: anyone admitted
    policies: list[dict[str, Any]] = [
        {
            "id": "everyone",
            "rules": ["deliver", "read", "subscriber-tokens"],
            "subjects": ["authenticated"],
        }
    ]
    for p in people:
        if not p.certificate:
            continue  # password-only principals read, they never write
        rid = f"write-{p.name}"
        rules.append(
            {
                "id": rid,
                "messages": list(WRITE_MESSAGES),
                "flows": ["ingress"],
                "permission": "allow",
                "key_exprs": _own_keys(p),
            }
        )
        subjects.append({"id": p.name, "cert_common_names": [p.name], "usernames": [p.name]})
        policies.append({"id": rid, "rules": [rid], "subjects": [p.name]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def _common(lease_ms: int = 2000) -> dict[str, Any]:
    return {
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "timestamping": {"enabled": True},
        "transport": {"link": {"tx": {"lease": lease_ms, "keep_alive": 4}, "protocols": ["tls"]}},
    }


def router_config(
    folder: Path,
    people: Sequence[Principal],
    *,
    listen: Sequence[str],
    password_listen: Sequence[str] = (),
) -> dict[str, Any]:
    """The router's Zenoh configuration (a dict for json5)."""
    rf = certs.node_files(folder, ROUTER)
    conf = _common()
    conf["mode"] = "router"
    conf["listen"] = {"endpoints": [*listen, *(f"{e}#enable_mtls=false" for e in password_listen)]}
    conf["connect"] = {"endpoints": []}
    conf["transport"]["link"]["tls"] = {
        "root_ca_certificate": str(certs.ca_certificate(folder)),
        "listen_certificate": str(rf.certificate),
        "listen_private_key": str(rf.private_key),
        "enable_mtls": True,
    }
    conf["transport"]["auth"] = {"usrpwd": {"dictionary_file": str(folder / certs.PASSWORDS)}}
    conf["access_control"] = access_control(people)
    return conf


def node_config(
    folder: Path, name: str, password: str, *, connect: Sequence[str], certificate: bool = True
) -> dict[str, Any]:
    """A node's (client) Zenoh configuration: its certificate and key in ``folder``, its
    password."""
    f = certs.node_files(folder, name)
    conf = _common()
    conf["mode"] = "client"
    conf["connect"] = {
        "endpoints": list(connect),
        "timeout_ms": -1,
        "retry": {"period_init_ms": 500, "period_max_ms": 4000, "period_increase_factor": 2},
    }
    tls: dict[str, Any] = {"root_ca_certificate": str(certs.ca_certificate(folder))}
    if certificate:
        tls.update(
            enable_mtls=True,  # a client sends its certificate only with this set
            connect_certificate=str(f.certificate),
            connect_private_key=str(f.private_key),
        )
    conf["transport"]["link"]["tls"] = tls
    conf["transport"]["auth"] = {"usrpwd": {"user": name, "password": password}}
    return conf


def config_path(folder: str | Path, name: str) -> Path:
    """Where :func:`write_profile` puts ``name``'s Zenoh configuration."""
    return Path(folder) / f"{name}.json5"


def write_profile(
    folder: str | Path,
    specs: Iterable[Any],
    *,
    router_listen: Sequence[str],
    connect: Sequence[str] | None = None,
    password_listen: Sequence[str] = (),
    password_users: Sequence[str] = (),
    install_dir: str | Path | None = None,
) -> list[Path]:
    """Write ``router.json5`` and one ``<node>.json5`` per principal of ``specs`` into the
    certificate folder (made by :func:`deploy.certs.make_certificates`); returns the paths.

    ``connect`` is what nodes dial (default: ``router_listen`` with ``0.0.0.0`` read as
    ``localhost``). ``password_users`` get a password-only configuration dialling
    ``password_listen``. ``install_dir`` is the folder's path on the hosts (default: here).
    """
    folder = Path(folder)
    where = Path(install_dir) if install_dir is not None else folder.resolve()
    people = principals(specs)
    people += [Principal(u, (), (), certificate=False) for u in password_users]
    if connect is None:
        connect = [e.replace("0.0.0.0", "localhost") for e in router_listen]
    written = []
    conf = router_config(where, people, listen=router_listen, password_listen=password_listen)
    written.append(_write(folder, ROUTER, conf))
    pw_connect = [e.replace("0.0.0.0", "localhost") for e in password_listen]
    for p in people:
        ep = connect if p.certificate else pw_connect
        password = certs.node_files(folder, p.name).password
        conf = node_config(where, p.name, password, connect=ep, certificate=p.certificate)
        written.append(_write(folder, p.name, conf))
    table = folder / WRITERS_FILE
    table.write_text(json.dumps({"writers": writers_table(people)}, indent=1) + "\n")
    written.append(table)
    return written


#: The profile's table of which writer names may write which slot keys (:func:`key_writers`).
WRITERS_FILE = "writers.json"


def writers_table(people: Iterable[Principal]) -> list[list[Any]]:
    """``[[slot key expression, [writer names]], ...]``: the access control's write rules,
    in the names a record's envelope gives (the blackboard nodes of each principal)."""
    return [[k, sorted(p.boards)] for p in people for k in p.writes if p.boards]


def key_writers(table: Sequence[Sequence[Any]]) -> Callable[[str], frozenset[str] | None]:
    """The blackboard's ``key_writers`` hook for a :func:`writers_table`: the names allowed on
    a slot key (every rule that includes it), ``None`` for a key no rule covers (the router's
    access control lets nobody put there)."""
    import zenoh

    rules = [(zenoh.KeyExpr(k), frozenset(names)) for k, names in table]

    def writers(key: str) -> frozenset[str] | None:
        try:
            ke = zenoh.KeyExpr(key)
        except Exception:  # not a key expression: no rule can include it
            return None
        found = [names for expr, names in rules if expr.includes(ke)]
        return frozenset().union(*found) if found else None

    return writers


def load_key_writers(config: str | Path) -> Callable[[str], frozenset[str] | None] | None:
    """The ``key_writers`` hook of the secure profile that ``config`` (a node's Zenoh file)
    belongs to, or ``None`` when its folder has no writers table (not the secure profile)."""
    path = Path(config).with_name(WRITERS_FILE)
    if not path.exists():
        return None
    try:
        table = json.loads(path.read_text())["writers"]
        return key_writers(table)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{path}: not a writers table ({exc})") from None


def _write(folder: Path, name: str, conf: dict[str, Any]) -> Path:
    path = config_path(folder, name)
    text = f"// Zenoh configuration of {name!r}: the secure profile (deploy/secure.py)\n"
    certs._write_private(path, (text + json.dumps(conf, indent=2) + "\n").encode())
    return path


def principal_names(specs: Iterable[Any]) -> list[str]:
    """Every certificate a mission plan needs: the router, the launcher and each node."""
    return [ROUTER, *(p.name for p in principals(specs))]


def has_certificates(folder: str | Path, names: Iterable[str]) -> list[str]:
    """The names of ``names`` whose certificate, key or password is missing in ``folder``
    (the CA counts as ``ca``)."""
    d = Path(folder)
    missing = [] if certs.ca_certificate(d).exists() else [certs.CA_NAME]
    for n in names:
        f = certs.node_files(d, n)
        if not (f.certificate.exists() and f.private_key.exists() and f.password_file.exists()):
            missing.append(n)
    return missing


def prepare(
    folder: str | Path,
    specs: Sequence[Any],
    *,
    router_listen: Sequence[str],
    hosts: Sequence[str] = (),
    make: bool = False,
) -> Path:
    """A certificate folder ready for ``specs``: with ``make``, a fresh CA and certificates
    where any is missing (what ``comets launch --secure`` does for a loopback run); without,
    ValueError naming what is missing. Writes the Zenoh configurations only where new
    certificates were made or a configuration is missing (a folder from ``comets certs`` keeps
    its own, e.g. its password-only endpoint); returns the folder."""
    d = Path(folder)
    names = principal_names(specs)
    missing = has_certificates(d, names)
    if missing and not make:
        raise ValueError(
            f"certificate folder {d} lacks {', '.join(missing)} "
            f"(make them with `comets certs {d} --mission-file MISSION.toml`)"
        )
    configs = [config_path(d, n) for n in names]
    if missing:
        certs.make_certificates(d, names, hosts=hosts, new_ca=certs.CA_NAME in missing)
    if missing or not all(c.exists() for c in configs):
        write_profile(d, specs, router_listen=router_listen)
    return d


def router_listen(folder: str | Path, listen: str) -> list[str]:
    """``listen`` plus the password-only endpoints of ``router.json5`` (explicit endpoints
    given to :func:`blackboard.config.build_config` replace the file's)."""
    path = config_path(folder, ROUTER)
    if not path.exists():
        return [listen]
    import zenoh

    found = json.loads(zenoh.Config.from_file(str(path)).get_json("listen/endpoints"))
    extra = [e for e in found if isinstance(e, str) and "enable_mtls=false" in e]
    return [listen, *(e for e in extra if e.split("#")[0] != listen)]


def launch_configs(
    folder: str | Path, specs: Sequence[Any], listen: str, router_ip: str, *, make: bool
) -> tuple[Path, Path, list[str]]:
    """What ``comets launch --secure`` runs with, prepared first (:func:`prepare`): the
    router's and the launcher's Zenoh configurations and the router's listen endpoints."""
    prepare(folder, specs, router_listen=[listen], hosts=[router_ip], make=make)
    return config_path(folder, ROUTER), config_path(folder, LAUNCHER), router_listen(folder, listen)
