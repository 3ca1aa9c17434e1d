"""Checks the application registers on key expressions (``Blackboard.register_validator``)."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import zenoh

Check = Callable[[Any], Any]
#: how many slot keys the look-up cache holds
MAX_CACHED_KEYS = 1 << 16


class Validators:
    """The registered checks, and for each slot key the ones that apply (cached)."""

    def __init__(self, prefix: str) -> None:
        self._prefix = prefix
        self._all: list[tuple[zenoh.KeyExpr, str, Check]] = []
        self._cache: dict[str, tuple[tuple[str, Check], ...]] = {}
        self._lock = threading.Lock()

    def register(self, keyexpr: str, fn: Check) -> None:
        """Also check values of slots matching ``keyexpr`` (relative) with ``fn(value)``."""
        with self._lock:
            self._all.append((zenoh.KeyExpr(self._prefix + keyexpr), keyexpr, fn))
            self._cache = {}

    def forget(self, keys: list[str]) -> None:
        """Drop the cached look-ups of ``keys``."""
        cache = self._cache
        for key in keys:
            cache.pop(key, None)

    def for_key(self, key: str) -> tuple[tuple[str, Check], ...]:
        """``(keyexpr, fn)`` of the checks that apply to slot ``key`` (often none)."""
        found = self._cache.get(key)
        if found is None:
            full = zenoh.KeyExpr(self._prefix + key)
            with self._lock:
                found = tuple((k, fn) for ke, k, fn in self._all if ke.intersects(full))
                if len(self._cache) >= MAX_CACHED_KEYS:  # bounded: start afresh
                    self._cache = {}
                self._cache[key] = found
        return found
