"""The blackboard's exceptions (no Zenoh here: the application catches them without it)."""

from __future__ import annotations


class BlackboardError(RuntimeError):
    """A blackboard operation that cannot be carried out."""


class SecondWriterError(BlackboardError):
    """A write to a slot that another live node owns."""


class RecordError(ValueError):
    """A record that cannot be encoded or was rejected on decode.

    ``reason`` is a short stable token (``"garbage"``, ``"truncated"``, ``"not_finite"``,
    ``"too_large"``, ``"type"``, ``"array"``, ``"envelope"``, ``"version"``, ``"validator"``
    ...) used as the key of the rejection counters; ``detail`` is the human message.
    """

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(f"{reason}: {message}")
        self.reason = reason
        self.detail = message
