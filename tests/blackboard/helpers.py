"""Shared helpers for blackboard tests: waiting on a condition, crafting raw records."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from blackboard.codec import encode


def wait_for(cond: Callable[[], Any], timeout: float = 10.0, step: float = 0.01) -> Any:
    """Poll ``cond`` until it returns something truthy or ``timeout`` passes; return it."""
    deadline = time.monotonic() + timeout
    while True:
        out = cond()
        if out or time.monotonic() > deadline:
            return out
        time.sleep(step)


def raw_record(
    value: Any,
    *,
    writer: str = "raw",
    incarnation: int = 7,
    born: float | None = None,
    seq: int = 1,
    timestamp: float | None = None,
    channel: int = 0,
    validate: bool = False,
) -> bytes:
    now = time.time()
    return encode(
        writer=writer,
        incarnation=incarnation,
        born=now - 10 if born is None else born,
        seq=seq,
        timestamp=now if timestamp is None else timestamp,
        channel=channel,
        value=value,
        validate=validate,
    )
