"""deploy.stop_signals: a stop signal is acted on even when another thread receives it."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

from deploy.stop_signals import StopEvent

ROOT = Path(__file__).resolve().parents[2]

#: SIGTERM goes to a helper thread (as the kernel may hand it to one of Zenoh's threads); the
#: main thread sleeps in an unbounded wait. A plain threading.Event never wakes there.
CHILD = textwrap.dedent(
    """
    import signal, threading, time
    from deploy.stop_signals import stop_on_signals

    stop = stop_on_signals()

    def other():
        time.sleep(0.3)
        signal.pthread_kill(threading.get_ident(), signal.SIGTERM)

    threading.Thread(target=other).start()
    print("stopped", stop.wait(), flush=True)
    """
)


def test_a_signal_taken_by_another_thread_still_stops_the_main_wait() -> None:
    proc = subprocess.run(
        [sys.executable, "-c", CHILD], cwd=ROOT, capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "stopped True"


def test_wait_keeps_the_event_semantics() -> None:
    stop = StopEvent()
    t0 = time.monotonic()
    assert stop.wait(0.3) is False
    assert time.monotonic() - t0 >= 0.3
    assert stop.wait(0) is False
    threading.Timer(0.2, stop.set).start()
    assert stop.wait() is True
    assert stop.wait(0) is True
