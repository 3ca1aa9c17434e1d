"""The DACLE node: the only place DACLE meets the blackboard (a thin shell around the core).

It watches ``uav/*/firesensor``, ``aiip/*/*/measures`` and ``aiip/*/*/view``; hands each record
(with its writer, incarnation and sequence number as identity) to a
:class:`~dacle.durable.DurableCore`; and writes what comes out: ``dacle/alarms/<id>`` and
``dacle/events`` on the control channel, ``dacle/grid`` on telemetry. Mission time for the
"far in the future" test comes from the simulator's ``clock`` slot when there is one. When the
input goes quiet for ``idle_drain`` seconds of wall time, the reorder window is drained so the
last records are not held back forever.

With a :class:`comets_core.lockstep.StepBarrier` (simulated missions) the wall-clock drain is
off: when every upstream node has completed step ``k`` and DACLE has processed their records,
everything up to that step's sensing time has arrived, so the reorder window is released then,
the outputs are written and step ``k`` is acknowledged. The run is then reproducible.

Free-running (``progress``, a :class:`comets_core.lockstep.ProgressReporter`): the records are
fused as they come, through the reorder window, and ``progress/dacle`` says up to which sensing
time everything received has been fused, so the mission can settle at its end.

In-process use (the mission runs several nodes in one process)::

    node = DacleNode(bb, DacleConfig(), state_dir=path).start()
    ...
    node.stop()
"""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path
from typing import Any

from blackboard import Board, Channel, Record, WatchHandle
from comets_core import keys
from comets_core.dem import DEM
from comets_core.lockstep import StepBarrier
from comets_core.messages import register_checks
from dacle.core import DacleConfig, Inbound, Outbound
from dacle.durable import DurableCore

log = logging.getLogger(__name__)

WATCHED = ("uav/*/firesensor", "aiip/*/*/measures", "aiip/*/*/view")
#: seconds DACLE may spend, when it stops, on the records that had already arrived
STOP_DRAIN_S = 5.0


class DacleNode:
    """DACLE on a blackboard (module docstring).

    Parameters
    ----------
    bb
        An open :class:`blackboard.Blackboard` (the node does not close it).
    config
        DACLE configuration (used when no saved state exists).
    dem
        Terrain for the grid heights and the line-of-sight test of eq. 12.
    state_dir
        Where the journal and snapshots live; None runs without persistence.
    idle_drain
        Wall seconds of quiet input after which the reorder window is drained.
    snapshot_every
        Inputs between snapshots.
    """

    def __init__(
        self,
        bb: Board,
        config: DacleConfig | None = None,
        *,
        dem: DEM | None = None,
        state_dir: str | Path | None = None,
        idle_drain: float = 1.0,
        snapshot_every: int = 500,
        fsync: bool = True,
        barrier: StepBarrier | None = None,
        progress: Any = None,
    ) -> None:
        self.bb = bb
        self.barrier = barrier
        self.progress = progress
        self.config = config
        self.dem = dem
        self.state_dir = state_dir
        self.idle_drain = idle_drain
        self.snapshot_every = snapshot_every
        self.fsync = fsync
        self.durable: DurableCore | None = None
        self._lock = threading.Lock()
        self._watches: list[WatchHandle] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._last_input = time.monotonic()
        self.errors = 0

    # ------------------------------------------------------------------ life cycle

    def start(self) -> DacleNode:
        """Recover the saved state, republish it, and start watching."""

        self._channels = {"control": Channel.CONTROL, "telemetry": Channel.TELEMETRY}
        # taken before anything is written: what a new writer sends while its readers are
        # still finding it could be lost (blackboard.Blackboard.claim)
        self.bb.claim(keys.DACLE_EVENTS, Channel.CONTROL)
        self.bb.claim(keys.DACLE_GRID, Channel.TELEMETRY)
        self.durable, pending = DurableCore.open(
            self.state_dir,
            self.config,
            self.dem,
            snapshot_every=self.snapshot_every,
            fsync=self.fsync,
        )
        with self._lock:
            self._publish(pending)
            self.durable.published()
        self._watches.append(self.bb.replicate(keys.CLOCK))
        register_checks(self.bb, WATCHED)  # invalid messages never reach the core
        for pattern in WATCHED:
            self._watches.append(self.bb.watch(pattern, self._on_record))
        self._stop.clear()
        loop = self._drain_loop if self.barrier is None else self._ack_loop
        self._thread = threading.Thread(target=loop, name="dacle-drain", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop watching and snapshot the state.

        Free-running, the records that had arrived are handled first (a slow link's last
        readings may still be queued behind fusion) and the reorder window is then released,
        since the mission is over and nothing older is coming. In lockstep the steps say what
        the mission fused: each was released, and what came after the last one is left out, as
        the embedded mission does (``launch`` equals ``mission``)."""
        deadline = time.monotonic() + STOP_DRAIN_S
        for w in self._watches if self.barrier is None else ():
            if not w.drain(max(deadline - time.monotonic(), 0.0)):
                log.warning("dacle: stopping with records still queued on %s", w.keyexpr)
        for w in self._watches:
            try:
                w.close()
            except Exception as exc:  # noqa: BLE001 - closing must not raise
                log.debug("watch close: %s", exc)
        self._watches.clear()
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        if self.barrier is not None:
            self.barrier.close()
        elif self.durable is not None:
            self._drain()
        with self._lock:
            if self.durable is not None:
                self.durable.snapshot()
                self.durable.close()

    def __enter__(self) -> DacleNode:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ------------------------------------------------------------------ records

    def _now(self) -> float | None:
        rec = self.bb.read(keys.CLOCK)
        if rec is None:
            return None
        v = rec.value
        if isinstance(v, dict):
            v = v.get("t")
        return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None

    def _on_record(self, rec: Record) -> None:
        inbound = Inbound(rec.key, rec.value, rec.writer, rec.seq, getattr(rec, "incarnation", 0))
        try:
            with self._lock:
                self._last_input = time.monotonic()
                outs = self.durable.handle(inbound, self._now())
                self._publish(outs)
                self.durable.published()
        except Exception:  # a bug here must not kill the watch thread: count, log, go on
            self.errors += 1
            log.exception("dacle: failed on %s", rec.key)
        finally:
            if self.barrier is not None:
                self.barrier.processed(rec.key, rec.seq, rec.incarnation)

    def _drain(self) -> None:
        """Release the reorder window and publish what comes out (never raises)."""
        try:
            with self._lock:
                outs = self.durable.drain()
                if outs:
                    self._publish(outs)
                    self.durable.published()
        except Exception:
            self.errors += 1
            log.exception("dacle: drain failed")

    def _drain_loop(self) -> None:
        while not self._stop.wait(min(self.idle_drain, 0.25)):
            if time.monotonic() - self._last_input >= self.idle_drain:
                self._drain()
            if self.progress is not None:
                with self._lock:
                    released = self.durable.core.fused_until
                self.progress.report(released)

    def _ack_loop(self) -> None:
        """Lockstep: release each completed step, publish, acknowledge (module docstring)."""
        k = 0
        while not self._stop.is_set():
            if not self.barrier.wait(k, timeout=0.2):
                continue
            self._drain()
            self.barrier.ack(k, self.barrier.upstream_time() or 0.0)
            k += 1

    def _publish(self, outs: list[Outbound]) -> None:
        for o in outs:
            seq = self.bb.write(o.key, o.value, channel=self._channels[o.channel])
            if self.barrier is not None:
                self.barrier.wrote(o.key, seq, self.bb.incarnation)

    def stats(self) -> dict[str, Any]:
        with self._lock:
            out = self.durable.stats() if self.durable else {}
        return out | {"node_errors": self.errors}
