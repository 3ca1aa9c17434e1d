"""Lockstep over the blackboard: deterministic "as fast as the consumers keep up" runs.

A simulated mission is a pipeline of nodes (vehicles → AIIP → DACLE → control centre →
vehicles) that talk only through the blackboard. Run freely, its outcome would depend on thread
timing. Instead every node publishes a *progress* slot ``progress/<node>`` after each step::

    {"step": k, "t": t_k, "outputs": {key: [seq, incarnation], ...}}

``outputs`` names the last record the node wrote on each of its keys up to step ``k``: its
sequence number and the incarnation of the board that wrote it. A downstream node acknowledges
step ``k`` only when every upstream node has acknowledged ``k`` *and* it has processed each of
those records (or a newer one of the same incarnation on the same key). Sequence numbers start
afresh with a restarted writer, so the incarnation is part of the watermark: a restarted AIIP's
first measures (seq 1) are not "covered" by its dead predecessor's seq 50, which the consumer
did process (seen once in CI: DACLE acknowledged the mission's last step before the restarted
AIIP's last measures had reached it, and never counted them). This is a watermark, as in
stream processing: it does not rely on records of different keys or channel classes arriving
in order, and a record a consumer never saw (a bulk frame replaced by a fresher one) is covered
by the newer one it did process.

The simulator is the source: it waits for the last node of the loop (the control centre) to
acknowledge step ``k`` before it computes step ``k + 1``, so the tasks it obeys at ``k + 1``
are exactly those decided from everything sensed up to ``k``.

**Free-running mode** (``comets mission --realtime``, docs/deploy.md): nobody waits. The
simulator advances on the wall clock; each node acts on records as they come (DACLE orders them
by sensing time through its reorder window, paper §4.2, and still fuses later ones). The nodes
then only *report* how far they are, on the same ``progress/<node>`` slots, with a
:class:`ProgressReporter`, so the monitor can follow the mission time and settle at the end
without taking part in any barrier.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Iterable
from typing import Any

from blackboard import Board, Channel, Record

PROGRESS_PREFIX = "progress"

log = logging.getLogger("comets.lockstep")


def progress_key(node: str) -> str:
    return f"{PROGRESS_PREFIX}/{node}"


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def parse_progress(value: Any) -> dict[str, Any] | None:
    """A progress record's value with its outputs as ``{key: (seq, incarnation)}``, or None
    if it is not one (a barrier must not fail on a malformed record from the network).

    >>> parse_progress({"step": 2, "t": 2.0, "outputs": {"uav/a/pose": [7, 42]}})
    {'step': 2, 't': 2.0, 'outputs': {'uav/a/pose': (7, 42)}}
    >>> parse_progress({"step": 2, "t": 2.0, "outputs": {"uav/a/pose": 7}}) is None
    True
    """
    if not isinstance(value, dict) or not _is_int(value.get("step")):
        return None
    t = value.get("t")
    outputs = value.get("outputs", {})
    if not isinstance(t, (int, float)) or isinstance(t, bool) or not isinstance(outputs, dict):
        return None
    runs: dict[str, tuple[int, int]] = {}
    for key, run in outputs.items():
        if not (isinstance(run, (list, tuple)) and len(run) == 2 and all(map(_is_int, run))):
            return None
        runs[str(key)] = (run[0], run[1])
    return {"step": value["step"], "t": float(t), "outputs": runs}


class StepBarrier:
    """One node's side of the lockstep.

    Parameters
    ----------
    bb
        the node's blackboard (a :class:`blackboard.Board`).
    node
        this node's name (its progress slot is ``progress/<node>``).
    upstream
        nodes whose step ``k`` must be complete before this node's step ``k`` is.
    consumes
        key-expression test; only upstream outputs on keys this node consumes must be
        processed before it acknowledges (a callable ``key -> bool``; default: all).
    """

    def __init__(
        self,
        bb: Board,
        node: str,
        upstream: Iterable[str],
        consumes: Callable[[str], bool] | None = None,
    ) -> None:
        self._channel = Channel.CONTROL  # the barrier's records are control: never dropped
        self.bb = bb
        self.node = node
        self.upstream = tuple(upstream)
        self._consumes = consumes or (lambda key: True)
        self._processed: dict[tuple[str, int], int] = {}  # (key, incarnation) -> seq
        self._progress: dict[str, dict[str, Any]] = {}
        self._outputs: dict[str, tuple[int, int]] = {}  # key -> (seq, incarnation)
        self._cond = threading.Condition()
        self._watches = [
            bb.watch(
                progress_key(u),
                self._on_progress,
            )
            for u in self.upstream
        ]
        self.step = -1

    # -- inputs -------------------------------------------------------------------------
    def _on_progress(self, rec: Record) -> None:
        node = rec.key.rsplit("/", 1)[-1]
        progress = parse_progress(rec.value)
        if progress is None:
            log.warning("lockstep: malformed %s from %s ignored", rec.key, rec.writer)
            return
        with self._cond:
            self._progress[node] = progress
            self._cond.notify_all()

    def processed(self, key: str, seq: int, incarnation: int) -> None:
        """Call after the record ``seq`` of ``key``, written by a board of ``incarnation``
        (its :class:`~blackboard.Record`'s), has been fully handled."""
        with self._cond:
            run = (key, incarnation)
            if seq > self._processed.get(run, -1):
                self._processed[run] = seq
            self._cond.notify_all()

    def wrote(self, key: str, seq: int, incarnation: int) -> None:
        """Call after this node's board of ``incarnation`` wrote ``seq`` on ``key`` (declared
        at the next ack)."""
        with self._cond:
            self._outputs[key] = (seq, incarnation)

    # -- barrier ------------------------------------------------------------------------
    def upstream_step(self) -> int:
        """The highest step every upstream node has acknowledged (−1 before any)."""
        with self._cond:
            return self._upstream_step()

    def _upstream_step(self) -> int:
        if not self.upstream:
            return 1 << 62
        steps = [self._progress.get(u, {}).get("step", -1) for u in self.upstream]
        return min(steps)

    def _complete(self, k: int) -> bool:
        if self._upstream_step() < k:
            return False
        for u in self.upstream:
            for key, (seq, incarnation) in self._progress[u].get("outputs", {}).items():
                if self._consumes(key) and self._processed.get((key, incarnation), -1) < seq:
                    return False
        return True

    def upstream_time(self) -> float | None:
        """Sensing time of the upstream step this node may now complete (the watermark)."""
        with self._cond:
            times = [self._progress.get(u, {}).get("t") for u in self.upstream]
        return None if not times or None in times else min(times)

    def wait(self, k: int, timeout: float | None = None) -> bool:
        """Block until step ``k`` is complete upstream; False on timeout."""
        with self._cond:
            return self._cond.wait_for(lambda: self._complete(k), timeout)

    def ack(self, k: int, t: float) -> None:
        """Declare step ``k`` (sensing time ``t``) done, with the outputs written so far."""
        with self._cond:
            outputs = {key: list(run) for key, run in self._outputs.items()}
        self.bb.write(
            progress_key(self.node),
            {"step": int(k), "t": float(t), "outputs": outputs},
            channel=self._channel,
        )
        self.step = k

    def close(self) -> None:
        for w in self._watches:
            w.close()
        with self._cond:
            self._cond.notify_all()


class ProgressReporter:
    """Free-running mode: publish ``progress/<node>`` without waiting for anyone.

    It has the part of :class:`StepBarrier`'s interface a source or a free-running node uses
    (``wait`` returns at once, ``processed``/``wrote`` only record), so the simulator's loop
    runs unchanged; ``report(t)`` publishes a new step only when the time moved on.
    """

    upstream: tuple[str, ...] = ()

    def __init__(self, bb: Board, node: str) -> None:
        from blackboard import Channel

        self._channel = Channel.CONTROL
        self.bb = bb
        self.node = node
        self.step = -1
        self._t = float("-inf")
        self._lock = threading.Lock()

    def processed(self, key: str, seq: int, incarnation: int) -> None:
        """Nothing to wait for: kept for the nodes' common code path."""

    def wrote(self, key: str, seq: int, incarnation: int) -> None:
        """Nothing downstream waits for outputs: kept for the nodes' common code path."""

    def wait(self, k: int, timeout: float | None = None) -> bool:
        return True

    def upstream_step(self) -> int:
        return 1 << 62

    def upstream_time(self) -> float | None:
        return None

    def ack(self, k: int, t: float) -> None:
        self.report(t, step=k)

    def report(self, t: float, step: int | None = None) -> None:
        """Say that everything sensed up to ``t`` has been handled (published if ``t`` grew)."""
        with self._lock:
            if not t > self._t:
                return
            self._t = float(t)
            self.step = self.step + 1 if step is None else int(step)
            value = {"step": self.step, "t": self._t, "outputs": {}}
        self.bb.write(progress_key(self.node), value, channel=self._channel)

    def close(self) -> None:
        """Nothing to release."""
