"""Identity: a record's writer name bound to the Zenoh session that writes for it.

Without credentials anyone on the network can put any envelope, so the blackboard binds what
it can observe. Every node holds the liveliness token ``@bb/id/<node>/<incarnation>/<zid>``
(its session's Zenoh id), and every sample carries the id of the session whose clock stamped
it (our writers always stamp; a client that does not is stamped by its router). A record is
refused as ``impersonation`` when

- its writer has a live identity token and the record is not of that writer's *current*
  incarnation (the first of its tokens still alive: a new incarnation is accepted only once the
  old one has left), or comes from another session than the one that token names;
- its writer has no live token (a raw client, a writer gone) and another session already
  sent that writer incarnation's records here (first seen wins, remembered for a bounded
  number of incarnations);
- an ``authenticate`` hook is given (see :data:`Authenticate`: a map from an authenticated
  session to its node name) and it does not name the writer;
- a ``key_writers`` hook is given (see :data:`KeyWriters`) and the writer is not one of the
  names it allows on the record's key. The secure profile gives the names its access control
  lets put on that key: since only their certificates may put there, a record naming another
  writer is forged by one of them, whatever session id its timestamp claims (a client can
  stamp a sample with any id).
"""

from __future__ import annotations

import logging
import threading
from collections import OrderedDict
from collections.abc import Callable, Collection

import zenoh

from blackboard.keys import identity_token, identity_tokens, parse_identity
from blackboard.lifecycle import undeclare

log = logging.getLogger("blackboard")

#: ``authenticate(source_zid) -> node name | None``: the node an authenticated session speaks
#: for (``None``: not authenticated); ``source_zid`` is the Zenoh id (hex) of the session that
#: sent a sample. With it, a record is accepted only from the session of its writer.
Authenticate = Callable[[str], "str | None"]

#: ``key_writers(key) -> names | None``: the writer names that may write slot ``key`` (relative
#: to the mission), ``None`` for no constraint. It must not change while the node runs.
KeyWriters = Callable[[str], "Collection[str] | None"]

#: how many writer incarnations without a live token a node remembers the first source of
MAX_UNANNOUNCED = 4096


class Identities:
    """The identity tokens of the mission, and the check of a record's source."""

    def __init__(
        self,
        session: zenoh.Session,
        prefix: str,
        node: str,
        incarnation: int,
        *,
        authenticate: Authenticate | None = None,
    ) -> None:
        self._prefix = prefix
        self.zid = str(session.zid())
        self._authenticate = authenticate
        # writer -> {incarnation: zid} of its live tokens, in the order they appeared
        self._live: dict[str, OrderedDict[tuple[int, str], None]] = {}
        self._first: OrderedDict[tuple[str, int], str | None] = OrderedDict()
        # (writer, incarnation) -> (source id object, epoch) of the last record found genuine;
        # the epoch moves with every token change, so a cached verdict never outlives one
        self._verified: dict[tuple[str, int], tuple[object, int]] = {}
        self._epoch = 0
        self._lock = threading.Lock()
        live = session.liveliness()
        self._sub = live.declare_subscriber(identity_tokens(prefix), self._on_token, history=True)
        self._token = live.declare_token(identity_token(prefix, node, incarnation, self.zid))

    def alive(self, node: str) -> bool:
        """Whether ``node`` holds an identity token (announced or not as a member)."""
        return node in self._live

    def check(self, writer: str, incarnation: int, source: object | None) -> str | None:
        """Why a record of ``writer``/``incarnation`` sent by session ``source`` (a Zenoh id,
        or the ``TimestampId`` of its sample) is refused as impersonation, or ``None``."""
        key = (writer, incarnation)
        seen = self._verified.get(key)
        if seen is not None and seen[1] == self._epoch and seen[0] == source:
            return None  # the same source as the last genuine record (the hot path)
        why = self._check(writer, incarnation, None if source is None else str(source))
        if why is None and source is not None:
            if len(self._verified) >= MAX_UNANNOUNCED:
                self._verified.clear()
            self._verified[key] = (source, self._epoch)
        return why

    def _check(self, writer: str, incarnation: int, source: str | None) -> str | None:
        if self._authenticate is not None:
            name = None if source is None else self._authenticate(source)
            if name != writer:
                return f"writer {writer!r}, but the authenticated source is {name!r}"
        key = (writer, incarnation)
        with self._lock:
            tokens = self._live.get(writer)
            if tokens:  # the first live token is the writer's current incarnation
                inc, zid = next(iter(tokens))
                if inc != incarnation:
                    return (
                        f"incarnation {incarnation} of {writer!r} while its incarnation {inc} "
                        "is alive"
                    )
                if zid != source:
                    return f"{writer!r} writes from session {zid}, this came from {source}"
                return None
            if key not in self._first:
                self._first[key] = source
                if len(self._first) > MAX_UNANNOUNCED:
                    self._first.popitem(last=False)
                return None
            first = self._first[key]
        if first != source:
            return f"{writer!r} incarnation {incarnation} came from session {first}, now {source}"
        return None

    def _on_token(self, sample: zenoh.Sample) -> None:
        try:
            node, inc, zid = parse_identity(self._prefix, str(sample.key_expr))
        except ValueError:
            return
        with self._lock:
            self._epoch += 1
            tokens = self._live.setdefault(node, OrderedDict())
            if sample.kind == zenoh.SampleKind.PUT:
                tokens[(inc, zid)] = None
            else:
                tokens.pop((inc, zid), None)
                if not tokens:
                    del self._live[node]

    def stop(self) -> None:
        """Stop following the tokens (the node is closing)."""
        undeclare(self._sub, "identity subscriber")

    def close(self) -> None:
        """Give up this node's identity token."""
        undeclare(self._token, "identity token")
