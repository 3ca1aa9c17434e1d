"""Close what is still open when the main thread ends, before the interpreter waits for threads.

Zenoh's callback threads are not daemons: a session left open when the program's main thread
ends keeps the interpreter waiting for them forever, and ``atexit`` handlers run only after that
wait. So a sentinel thread of ours (not a daemon either) joins the main thread, which returns as
soon as the main thread has finished, and then closes every blackboard and mesh still open. It
uses only public ``threading`` API; it starts with the first object registered (again in a
forked child, whose threads did not survive the fork).
"""

from __future__ import annotations

import logging
import os
import threading
import weakref
from typing import Any, Protocol

log = logging.getLogger("blackboard")


class _Closable(Protocol):
    def close(self) -> None: ...


_OPEN: weakref.WeakSet[_Closable] = weakref.WeakSet()
_lock = threading.Lock()
_sentinel_pid: int | None = None


def close_at_exit(obj: _Closable) -> None:
    """Have ``obj.close()`` called when the main thread ends, if it is still open then."""
    global _sentinel_pid
    with _lock:
        _OPEN.add(obj)
        if _sentinel_pid == os.getpid():
            return
        _sentinel_pid = os.getpid()
    threading.Thread(target=_close_after_main, name="bb-exit", daemon=False).start()


def close_all() -> None:
    """Close every registered object that is still open (errors are logged, never raised)."""
    for obj in list(_OPEN):
        try:
            obj.close()
        except Exception:  # exit must go on: say what failed and close the others
            log.exception("blackboard: closing %r at exit failed", obj)


def _close_after_main() -> None:
    threading.main_thread().join()
    close_all()


def undeclare(entity: Any, what: str) -> None:
    """``entity.undeclare()``; failing because the session is already closed is logged."""
    if entity is None:
        return
    try:
        entity.undeclare()
    except Exception as exc:  # the session is already closed: nothing is left to undeclare
        log.debug("blackboard: undeclare %s: %s", what, exc)
