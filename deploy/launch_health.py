"""Is the launched mission still whole? The launcher's view of its nodes while it runs.

The launcher (:mod:`deploy.launch`) asks three questions while the mission runs, each one
:meth:`MissionHealth.ok` answers at once: are the node processes alive (the supervisor restarts
what died, :data:`deploy.supervise.POLICIES`), is every node's blackboard still in the mission
(a remote node that died leaves it), and does the lockstep still move (:mod:`deploy.stall`)?
At the start it waits for every node to join, at the end for the vehicles' last step and every
node's final counters (``stats/<node>``).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

from blackboard.board import Board
from deploy.faults import FaultActions
from deploy.node_process import STATS_PREFIX, STOPPED_PREFIX
from deploy.plan import ROUTER, NodeSpec
from deploy.stall import StallWatch
from deploy.supervise import Child, Supervisor

log = logging.getLogger(__name__)

#: s after a process restart during which its blackboard may be absent (it is rejoining).
REJOIN_GRACE_S = 30.0
#: s after a restart during which the stall watch is paused (and how long it then pauses).
RESTART_PAUSE_S = 30.0
#: Polling periods (s) of the waits.
POLL_S = 0.05
#: s a node that exited without final counters is waited for (a dead node sends none).
EXITED_GRACE_S = 1.0


class MissionHealth:
    """The nodes of one launch as the launcher's monitor board sees them.

    Parameters
    ----------
    board
        the launcher's monitor board (watches ``stats/*`` and ``launch/stopped/*``).
    specs
        the planned node processes (:func:`deploy.plan.plan`).
    supervisor
        starts, restarts and stops them.
    actions
        the fault profile's node actions (a suspended node is not "gone").
    stall_timeout
        s of wall time without lockstep progress after which the mission is stalled.
    children
        returns every child process to consider (the supervisor's and a role's own).
    """

    def __init__(
        self,
        board: Board,
        specs: list[NodeSpec],
        supervisor: Supervisor,
        actions: FaultActions,
        stall_timeout: float,
        children: Callable[[], list[Child]],
    ) -> None:
        self.board = board
        self.specs = specs
        self.sup = supervisor
        self.actions = actions
        self._children = children
        self.stall = StallWatch(board, stall_timeout)
        self.stalled: str | None = None  # the stall watch's reason, once it fired
        self._lock = threading.Lock()
        self._stats: dict[str, dict[str, Any]] = {}
        self._stopped: dict[str, float] = {}
        board.watch(f"{STATS_PREFIX}/*", self._on_stats)
        board.watch(f"{STOPPED_PREFIX}/*", self._on_stopped)

    # -- what the nodes report ---------------------------------------------------------------
    def _on_stats(self, rec: Any) -> None:
        if isinstance(rec.value, dict):
            with self._lock:
                self._stats[rec.key.rsplit("/", 1)[-1]] = rec.value

    def _on_stopped(self, rec: Any) -> None:
        t = rec.value.get("t") if isinstance(rec.value, dict) else None
        if isinstance(t, (int, float)):
            with self._lock:
                self._stopped[rec.key.rsplit("/", 1)[-1]] = float(t)

    def stats(self) -> dict[str, dict[str, Any]]:
        """The final counters received so far, per blackboard node."""
        with self._lock:
            return dict(self._stats)

    def expected_boards(self) -> set[str]:
        return {b for s in self.specs for b in s.boards}

    # -- while it runs -------------------------------------------------------------------
    def ok(self) -> bool:
        """Processes alive (restarting what died), blackboards present, lockstep moving."""
        return self.alive() and self.present() and self.moving()

    def alive(self) -> bool:
        """Restart what died; False if a process is gone for good."""
        return self.sup.check()

    def present(self, grace: float = REJOIN_GRACE_S) -> bool:
        """Every node's blackboard still in the mission, but for those of a process restarted
        less than ``grace`` s ago (they are rejoining)."""
        restarting = self.sup.restarting(grace)
        if ROUTER in restarting:
            return True  # everyone reconnects after a router restart
        present = self.board.nodes()
        gone = self.expected_boards() - present - self.actions.suspended(present)
        gone -= {b for s in self.specs if s.name in restarting for b in s.boards}
        # a local process that is alive but silent is not "gone": the stall watch decides
        alive = {c.name for c in self._children() if c.alive()}
        gone -= {b for s in self.specs if s.name in alive for b in s.boards}
        if gone:
            log.error("node(s) %s left the mission", ", ".join(sorted(gone)))
        return not gone

    def moving(self) -> bool:
        """False once the lockstep stalled; a restart pauses the watch."""
        if self.sup.restarting(1.0):
            self.stall.pause(RESTART_PAUSE_S)
        reason = self.stall.check()
        if reason:
            log.error("%s", reason)
            self.stalled = reason
        return reason is None

    # -- the start and the end -----------------------------------------------------------
    def wait_join(self, timeout: float) -> bool:
        """Wait until every node's blackboard is present (the lockstep waits anyway; this
        names the node that never came); False if a node process exited meanwhile."""
        want = self.expected_boards()
        deadline = time.monotonic() + timeout
        while True:
            missing = want - self.board.nodes()
            if not missing:
                return True
            if not self.alive():
                return False  # a node exited before the mission started
            if time.monotonic() > deadline:
                raise RuntimeError(
                    f"node(s) {', '.join(sorted(missing))} did not join within {timeout:.0f} s"
                )
            time.sleep(2 * POLL_S)

    def wait_rejoined(self, timeout: float) -> set[str]:
        """Free-running end: wait until every node's blackboard is present again (a link
        that was down when the mission ended holds the vehicles' last records until it is
        back, and their readers catch up on a writer's return: blackboard.repair). The
        boards still missing after ``timeout`` (empty when all came back)."""
        want = self.expected_boards()
        deadline = time.monotonic() + timeout
        while (missing := want - self.board.nodes()) and time.monotonic() < deadline:
            time.sleep(POLL_S)
        return missing

    def wait_vehicles_stopped(self, timeout: float) -> float | None:
        """The mission time of the last step every vehicle completed (None on timeout).

        Vehicles stop at the same step unless the stop record reached one just after it
        began the next step; the lockstep never completes a step some vehicle missed, so the
        earliest last step is the one the others finish."""
        want = {s.name for s in self.specs if s.is_vehicle}
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                if want <= set(self._stopped):
                    return min(self._stopped[v] for v in want)
            time.sleep(POLL_S)
        return None

    def wait_stopped(self, timeout: float) -> None:
        """After ``all``: wait for every node's final counters and (local) every exit."""
        want = self.expected_boards()
        deadline = time.monotonic() + timeout
        all_exited: float | None = None
        while time.monotonic() < deadline:
            have = set(self.stats())
            nodes: list[Child] = [c for c in self._children() if c.name != ROUTER]
            exited = not any(c.alive() for c in nodes)
            if want <= have and exited:
                return
            if exited and nodes:  # a node that died sends no counters
                all_exited = all_exited or time.monotonic()
                if time.monotonic() - all_exited > EXITED_GRACE_S:
                    return
            time.sleep(POLL_S)
