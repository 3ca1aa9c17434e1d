"""How the standalone commands (router, sim, dacle, aiip, linkproxy) learn to stop.

SIGINT (Ctrl-C) and SIGTERM (a supervisor, ``kill``) mean the same to them: finish the current
step and close in order. Both set one event that the command's main loop waits on, so neither
interrupts a blackboard call half-way the way a ``KeyboardInterrupt`` would.
"""

from __future__ import annotations

import signal
import threading

__all__ = ["stop_on_signals"]


def stop_on_signals() -> threading.Event:
    """An event set by the next SIGINT or SIGTERM (call from the main thread)."""
    stop = threading.Event()

    def on_signal(_signum: int, _frame: object) -> None:
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    return stop
