"""glibc's malloc, tuned for long-running ``comets`` processes: few arenas, trimmed regularly.

By default glibc opens up to 8 malloc arenas per core as threads allocate, and Zenoh's runtime
threads run the blackboard's callbacks. A long mission's memory then rises in steps at random
moments as new arenas fill and are never handed back: DACLE rose in ~23 MiB steps (+10 % over
8 minutes of a soak). With 2 arenas it stayed flat, and every process was smaller
(docs/deploy.md, "Malloc arenas").

Two ways in, for the same limit: :func:`limit_arenas` at the start of every ``comets`` command
(the command run by hand: a launcher, a node on a vehicle's computer), and the environment of
every process the launcher starts (:data:`ENV`), which glibc reads before any Python runs. The
user's own ``MALLOC_ARENA_MAX`` wins over both.

Freed memory inside an arena stays in the process: glibc gives back only the top of a heap.
Frames and records of many sizes, allocated and freed on Zenoh's threads, leave free holes that
count in the RSS. In a soak the launcher's second arena held 16 MiB free in 55 chunks, and its
RSS grew by ~1 MiB a minute while the memory in use grew by 0.2; one ``malloc_trim(0)`` gave
10 MiB back at once. So every ``comets`` command trims (:func:`trim_every`) once a minute:
``malloc_trim`` returns the free pages of every arena (``madvise``), in a few milliseconds.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import logging
import os
import platform
import threading
import time

log = logging.getLogger(__name__)

#: the environment variable glibc reads at start-up
ENV = "MALLOC_ARENA_MAX"

#: the arenas a ``comets`` process gets unless the environment says otherwise
ARENAS = 2

#: how often :func:`trim_every` gives free memory back, by default (s)
TRIM_EVERY = 60.0

_M_ARENA_MAX = -8  # mallopt's parameter number, glibc's malloc.h


@functools.cache
def _libc() -> ctypes.CDLL | None:
    """glibc, loaded once (``find_library`` runs a subprocess: not at every start and trim)."""
    if platform.libc_ver()[0] != "glibc":
        return None
    try:
        return ctypes.CDLL("libc.so.6", use_errno=True)
    except OSError:
        name = ctypes.util.find_library("c")  # another soname: ask the system
    try:
        return ctypes.CDLL(name, use_errno=True) if name else None
    except OSError as exc:
        log.debug("no C library to tune: %s", exc)
        return None


def limit_arenas(arenas: int = ARENAS) -> bool:
    """Limit this process's malloc arenas to ``arenas`` (``mallopt(M_ARENA_MAX)``), before its
    threads start allocating. Leaves the limit alone where the environment sets
    ``MALLOC_ARENA_MAX`` or the C library is not glibc; returns whether it set it.

    Examples
    --------
    On glibc, unless the environment chose:

    >>> import os
    >>> limit_arenas() == (os.environ.get("MALLOC_ARENA_MAX") is None)
    True
    """
    libc = None if os.environ.get(ENV) is not None else _libc()
    if libc is None:
        return False
    try:
        return bool(libc.mallopt(_M_ARENA_MAX, int(arenas)))
    except AttributeError as exc:  # no mallopt in it
        log.debug("malloc arenas left at glibc's default: %s", exc)
        return False


def trim() -> bool:
    """Give the free memory of every malloc arena back to the system (``malloc_trim(0)``);
    whether any was given back. ``False`` where the C library is not glibc.

    """
    libc = _libc()
    if libc is None:
        return False
    try:
        return bool(libc.malloc_trim(0))
    except AttributeError:
        return False


def trim_every(seconds: float = TRIM_EVERY) -> threading.Thread | None:
    """Start a daemon thread that calls :func:`trim` every ``seconds``; ``None`` (no thread)
    where there is nothing to trim (not glibc) or ``seconds`` is not positive.

    Examples
    --------
    >>> trim_every(0) is None  # never
    True
    """
    if seconds <= 0 or _libc() is None:
        return None

    def loop() -> None:
        while True:
            time.sleep(seconds)
            trim()

    thread = threading.Thread(target=loop, name="malloc-trim", daemon=True)
    thread.start()
    return thread
