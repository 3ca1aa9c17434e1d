"""glibc's malloc arenas for every ``comets`` process.

By default glibc opens up to 8 malloc arenas per core as threads allocate, and Zenoh's runtime
threads run the blackboard's callbacks. A long mission's memory then rises in steps at random
moments as new arenas fill and are never handed back: DACLE rose in ~23 MiB steps (+10 % over
8 minutes of a soak). With 2 arenas it stayed flat, and every process was smaller
(docs/deploy.md, "Malloc arenas").

Two ways in, for the same limit: :func:`limit_arenas` at the start of every ``comets`` command
(the command run by hand: a launcher, a node on a vehicle's computer), and the environment of
every process the launcher starts (:data:`ENV`), which glibc reads before any Python runs. The
user's own ``MALLOC_ARENA_MAX`` wins over both.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
import os
import platform

log = logging.getLogger(__name__)

#: the environment variable glibc reads at start-up
ENV = "MALLOC_ARENA_MAX"

#: the arenas a ``comets`` process gets unless the environment says otherwise
ARENAS = 2

_M_ARENA_MAX = -8  # mallopt's parameter number, glibc's malloc.h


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
    if os.environ.get(ENV) is not None or platform.libc_ver()[0] != "glibc":
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return bool(libc.mallopt(_M_ARENA_MAX, int(arenas)))
    except (OSError, AttributeError) as exc:  # no libc to load, or no mallopt in it
        log.debug("malloc arenas left at glibc's default: %s", exc)
        return False
