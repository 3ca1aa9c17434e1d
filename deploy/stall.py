"""The lockstep never waits forever: the launcher's stall watch (``comets launch
--stall-timeout``).

Every lockstep node writes ``progress/<node>`` = ``{"step", "t", "outputs": {key: [seq,
incarnation]}}`` after each step (:mod:`comets_core.lockstep`). When no node's progress moves
for ``timeout`` s of wall time, the mission is stalled: the watch names the node that is
furthest behind, the step it has not completed, and the keys (with the sequence numbers) that
the nodes ahead of it wrote for that step: one of those records never reached it, or it cannot
process it. The launcher then ends the mission with that reason instead of hanging.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

from blackboard.board import Board
from comets_core.lockstep import PROGRESS_PREFIX, parse_progress

#: Lockstep order (deploy/nodes.py): vehicles → AIIPs → DACLE → control centre.
_PIPELINE = {"sim": 0, "aiip": 1, "dacle": 2, "control": 3}


class StallWatch:
    """Watch ``progress/*`` on a blackboard; :meth:`check` says why the mission is stalled."""

    def __init__(
        self, bb: Board, timeout: float, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self.timeout = float(timeout)
        self._clock = clock
        self._lock = threading.Lock()
        self._progress: dict[str, dict[str, Any]] = {}
        self._moved = clock()
        self.paused_until = 0.0  # e.g. while a node restarts
        bb.watch(f"{PROGRESS_PREFIX}/*", self._on_progress)

    def _on_progress(self, rec: Any) -> None:
        progress = parse_progress(rec.value)
        if progress is None:
            return
        with self._lock:
            self._progress[rec.key.rsplit("/", 1)[-1]] = progress
            self._moved = self._clock()

    def pause(self, seconds: float) -> None:
        """Do not call a stall during the next ``seconds`` (a node is being restarted)."""
        with self._lock:
            self.paused_until = max(self.paused_until, self._clock() + seconds)
            self._moved = max(self._moved, self._clock())

    def check(self) -> str | None:
        """None while progress moves; else the reason the mission is stalled."""
        now = self._clock()
        with self._lock:
            if now < self.paused_until or now - self._moved < self.timeout:
                return None
            progress = dict(self._progress)
            idle = now - self._moved
        return describe_stall(progress, idle)


def describe_stall(progress: dict[str, dict[str, Any]], idle: float) -> str:
    """Which node is behind, which step, and the records of that step it waits for."""
    if not progress:
        return f"stalled: no lockstep progress for {idle:.0f} s (no node completed a step)"
    steps = {n: int(p.get("step", -1)) for n, p in progress.items()}
    # among the nodes furthest behind, the first of the pipeline is the one blocking the others
    behind = min(steps, key=lambda n: (steps[n], _PIPELINE.get(n.split("-", 1)[0], 9), n))
    k = steps[behind] + 1
    ahead = sorted(n for n, s in steps.items() if s >= k)
    waited = []
    for n in ahead:
        for key, (seq, _) in sorted((progress[n].get("outputs") or {}).items()):
            waited.append(f"{key}#{seq} ({n})")
    what = ", ".join(waited[:6]) + (" …" if len(waited) > 6 else "")
    return (
        f"stalled: {behind} has not completed step {k} for {idle:.0f} s; "
        f"ahead: {', '.join(ahead) or 'none'}; records of that step: {what or 'none'}"
    )
