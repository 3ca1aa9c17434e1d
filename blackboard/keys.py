"""Names in the blackboard's key space: mission/node chunks, slot keys, infrastructure keys.

Every slot is ``comets/<mission>/<key>``; infrastructure lives under the verbatim chunk ``@bb``,
which wildcards never match (see docs/blackboard.md, Key space). No Zenoh import here.
"""

from __future__ import annotations

#: the verbatim chunk under which the blackboard's own keys live
INFRA = "@bb"
#: characters a mission or node name (one key chunk) may not hold
NAME_FORBIDDEN = "/*$?#@ "
#: the longest node name a record may carry
MAX_NAME_LEN = 255


def check_chunk(name: str, what: str) -> str:
    """``name`` if it is one key chunk (a mission or node name); ``ValueError`` otherwise."""
    if not isinstance(name, str) or not name or any(c in name for c in NAME_FORBIDDEN):
        raise ValueError(f"{what} must be a non-empty key chunk without / * $ ? # @, got {name!r}")
    return name


def check_key(key: str, *, pattern: bool) -> str:
    """``key`` if it is a relative slot key (``pattern``: wildcards allowed); ``ValueError``."""
    if not isinstance(key, str) or not key or key.startswith("/") or key.endswith("/"):
        raise ValueError(f"key must be a relative key like 'uav/heliv/pose', got {key!r}")
    for chunk in key.split("/"):
        if not chunk or chunk.startswith("@") or any(c in chunk for c in "$?# "):
            raise ValueError(f"bad key chunk {chunk!r} in {key!r}")
        if not pattern and "*" in chunk:
            raise ValueError(f"a slot key cannot contain wildcards: {key!r}")
    return key


def mission_prefix(mission: str) -> str:
    """The Zenoh key prefix of a mission's slots."""
    return f"comets/{mission}/"


def node_token(prefix: str, node: str) -> str:
    """The liveliness token of a live node."""
    return f"{prefix}{INFRA}/node/{node}"


def claim_token(prefix: str, node: str, t_ns: int, key: str) -> str:
    """The liveliness token by which ``node`` claims slot ``key`` (claimed at ``t_ns``)."""
    return f"{prefix}{INFRA}/claim/{node}/{t_ns}/{key}"


def claims_of(prefix: str, key: str | None = None) -> str:
    """The key expression of every claim token (``key=None``) or of the claims on ``key``."""
    return f"{prefix}{INFRA}/claim/**" if key is None else f"{prefix}{INFRA}/claim/*/*/{key}"


def parse_claim(prefix: str, full: str) -> tuple[str, int, str]:
    """``(node, t_ns, key)`` of a claim token's key; ``ValueError`` if it is not one."""
    rest = full[len(prefix) + len(INFRA) + len("/claim/") :]
    node, t, key = rest.split("/", 2)
    return node, int(t), key


def identity_token(prefix: str, node: str, incarnation: int, zid: str) -> str:
    """The liveliness token binding ``node``'s ``incarnation`` to its session's Zenoh id."""
    return f"{prefix}{INFRA}/id/{node}/{incarnation}/{zid}"


def identity_tokens(prefix: str) -> str:
    """The key expression of every identity token."""
    return f"{prefix}{INFRA}/id/*/*/*"


def parse_identity(prefix: str, full: str) -> tuple[str, int, str]:
    """``(node, incarnation, zid)`` of an identity token's key; ``ValueError`` otherwise."""
    node, inc, zid = full[len(prefix) + len(INFRA) + len("/id/") :].split("/")
    return node, int(inc), zid


def stats_key(prefix: str, node: str) -> str:
    """The key of a node's stats queryable."""
    return f"{prefix}{INFRA}/stats/{node}"


def key_matches(keyexpr: str, key: str) -> bool:
    """Whether slot ``key`` matches ``keyexpr`` (``*`` one chunk, ``**`` any number of them).

    The matching of Zenoh key expressions, for the parts of the blackboard that run without
    Zenoh (:mod:`blackboard.memory`).

    Examples
    --------
    >>> key_matches("uav/*/pose", "uav/heliv/pose"), key_matches("aiip/**", "aiip/h/ir/m")
    (True, True)
    >>> key_matches("uav/*", "uav/heliv/pose"), key_matches("a/**/b", "a/b")
    (False, True)
    """
    return _match(keyexpr.split("/"), key.split("/"))


def _match(pattern: list[str], chunks: list[str]) -> bool:
    if not pattern:
        return not chunks
    head, rest = pattern[0], pattern[1:]
    if head == "**":
        return any(_match(rest, chunks[i:]) for i in range(len(chunks) + 1))
    if not chunks:
        return False
    return (head == "*" or head == chunks[0]) and _match(rest, chunks[1:])
