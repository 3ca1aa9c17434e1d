"""How the standalone commands (router, sim, dacle, aiip, linkproxy) learn to stop.

SIGINT (Ctrl-C) and SIGTERM (a supervisor, ``kill``, a launcher's parent-death signal) mean the
same to them: finish the current step and close in order. Both set one event that the command's
main loop waits on, so neither interrupts a blackboard call half-way the way a
``KeyboardInterrupt`` would.

The stop event takes no lock when it is set. A handler runs in the main thread between two
bytecodes, possibly in the middle of that same thread's ``Event.set()``: a second SIGTERM
(a parent-death signal on top of a supervisor's, or a double Ctrl-C) then waited forever on the
lock the interrupted ``set()`` held. A router whose launcher was killed -9 stayed alive that way
(2 of 8 tries of the killed-launcher test). :meth:`StopEvent.wait` therefore polls a flag in
short sleeps, which signals interrupt, instead of blocking on a lock: a handler that another
thread received (the kernel may hand the signal to one of Zenoh's threads) also runs within
one slice.
"""

from __future__ import annotations

import signal
import time

__all__ = ["SLICE_S", "StopEvent", "stop_on_signals"]

#: Longest single sleep of :meth:`StopEvent.wait`: the most a stop can wait to be noticed.
SLICE_S = 0.1


class StopEvent:
    """A stop flag that a signal handler may set at any moment (:meth:`set` takes no lock),
    with :class:`threading.Event`'s ``is_set`` and ``wait``."""

    def __init__(self) -> None:
        self._set = False  # one attribute store: atomic under the GIL, safe in a handler

    def set(self) -> None:
        self._set = True

    def is_set(self) -> bool:
        return self._set

    def wait(self, timeout: float | None = None) -> bool:
        """True once set; False if ``timeout`` seconds passed first (None: no limit)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while not self._set:
            left = SLICE_S if deadline is None else min(SLICE_S, deadline - time.monotonic())
            if left <= 0:
                return False
            time.sleep(left)
        return True


def stop_on_signals() -> StopEvent:
    """An event set by the next SIGINT or SIGTERM (call from the main thread)."""
    stop = StopEvent()

    def on_signal(_signum: int, _frame: object) -> None:
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    return stop
