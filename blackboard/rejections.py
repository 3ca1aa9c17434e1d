"""Counting refused records: per reason, logged once per writer and reason, never raised."""

from __future__ import annotations

import logging
import threading

log = logging.getLogger("blackboard")


class Rejections:
    """The rejection counters of one node (``stats()["rejected"]``)."""

    def __init__(self, node: str) -> None:
        self.node = node
        self._counts: dict[str, int] = {}
        self._logged: set[tuple[str, str]] = set()
        self._lock = threading.Lock()

    def __call__(self, reason: str, detail: str, writer: str, key: str) -> None:
        """Count one refused record; the first of each writer and reason is logged."""
        with self._lock:
            self._counts[reason] = self._counts.get(reason, 0) + 1
            first = (writer, reason) not in self._logged
            if first:
                self._logged.add((writer, reason))
        if first:
            log.warning(
                "node %s rejected a record on %s from %s (%s): %s; further ones from this "
                "writer for this reason are only counted",
                self.node,
                key,
                writer,
                reason,
                detail,
            )

    def counts(self) -> dict[str, int]:
        """A copy of the counters, per reason."""
        with self._lock:
            return dict(self._counts)
