"""The AIIP node of one camera: the package's only contact with the blackboard (paper §2.2).

It watches ``uav/<uav>/cam/<cam>/frame``, runs :class:`aiip.pipeline.FrameProcessor` on each
frame and writes ``aiip/<uav>/<cam>/measures`` and ``aiip/<uav>/<cam>/view``. On board or on the
ground is only a matter of where the process runs: the keys are the same.

While the vehicle's task is ``observe`` (paper §5, Figure 18) it also stabilizes the
sequence (:class:`aiip.stabilize.Stabilizer`) and writes each stabilized frame, as JPEG, on
``aiip/<uav>/<cam>/stabilized`` (bulk).

With a :class:`comets_core.lockstep.StepBarrier` (simulated missions) it acknowledges each
simulation step once it has processed the frames of that step.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Any

import cv2
import numpy as np

from aiip.pipeline import FrameError, FrameProcessor, FrameResult
from aiip.stabilize import Stabilizer, warp_to_reference
from blackboard import Board, Channel, Record
from comets_core import keys
from comets_core.lockstep import StepBarrier
from comets_core.messages import Frame, MessageError, Task, register_checks

log = logging.getLogger(__name__)


class AiipNode:
    """Segment and geolocate the frames of ``uav``/``cam`` as they arrive.

    Parameters
    ----------
    bb
        the node's :class:`blackboard.Blackboard`.
    uav, cam
        which camera this AIIP serves.
    processor
        the pure per-frame processing.
    barrier
        optional lockstep with the simulator (``upstream`` = the vehicle node).
    on_result
        optional callback ``(FrameResult) -> None`` (the mission collects frames for its
        report with it).
    frame_queue
        frames kept waiting while one is processed (default: the blackboard's
        bound). Free-running missions use 1: a frame nobody read yet is replaced by a fresher
        one, so a slow AIIP works on the newest image instead of a growing backlog.
    """

    def __init__(
        self,
        bb: Board,
        uav: str,
        cam: str,
        processor: FrameProcessor,
        *,
        barrier: StepBarrier | None = None,
        on_result: Any = None,
        stabilize_quality: int = 80,
        lost_frame_timeout: float = 5.0,
        frame_queue: int | None = None,
    ) -> None:
        self._control = Channel.CONTROL
        self._bulk = Channel.BULK
        self.stabilize_quality = int(stabilize_quality)
        self.lost_frame_timeout = float(lost_frame_timeout)
        self._stabilizer: Stabilizer | None = None
        self._observing = False
        self.stabilized_frames = 0
        self.bb = bb
        self.uav, self.cam = uav, cam
        self.processor = processor
        self.barrier = barrier
        self.on_result = on_result
        self.frame_key = keys.uav_frame(uav, cam)
        self.measures_key = keys.aiip_measures(uav, cam)
        self.view_key = keys.aiip_view(uav, cam)
        self.stabilized_key = keys.aiip_stabilized(uav, cam)
        self.task_key = keys.uav_task(uav)
        self.frame_queue = frame_queue
        self.frames_processed = 0
        self.frames_failed = 0
        self.frames_dropped: dict[str, int] = {}  # by reason (aiip.pose_quality)
        self._lock = threading.Lock()
        self._watch = None
        self._acker: threading.Thread | None = None
        self._stop = threading.Event()
        self._last_t = 0.0

    def start(self) -> AiipNode:
        register_checks(self.bb, (self.task_key, self.frame_key))  # invalid ones never arrive
        self._task_watch = self.bb.watch(self.task_key, self._on_task)
        self._watch = self.bb.watch(self.frame_key, self._on_frame, maxsize=self.frame_queue)
        if self.barrier is not None:
            self._acker = threading.Thread(
                target=self._ack_loop, name=f"aiip-{self.uav}-{self.cam}-ack", daemon=True
            )
            self._acker.start()
        return self

    def _on_task(self, rec: Record) -> None:
        try:
            observing = Task.from_dict(rec.value).kind == "observe"
        except MessageError as exc:
            log.warning("aiip %s/%s: bad task ignored: %s", self.uav, self.cam, exc)
            return
        with self._lock:
            if observing and not self._observing:
                self._stabilizer = Stabilizer()  # a new observation: a new reference frame
            self._observing = observing

    def _stabilize(self, result: FrameResult) -> None:
        """Register the frame to the observation's reference and publish it (§3.3)."""
        assert self._stabilizer is not None
        info = self._stabilizer.update(result.image)
        warped = warp_to_reference(result.image, info.H)
        bgr = warped if warped.ndim == 2 else cv2.cvtColor(warped, cv2.COLOR_RGB2BGR)
        ok, jpeg = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, self.stabilize_quality])
        if not ok:
            return
        value = {
            "t": result.measures.t,
            "uav": self.uav,
            "cam": self.cam,
            "frame_seq": result.measures.frame_seq,
            "jpeg": jpeg.tobytes(),
            "H": np.asarray(info.H, dtype=np.float64),
            "registered": bool(info.ok),
        }
        self.bb.write(self.stabilized_key, value, self._bulk)
        self.stabilized_frames += 1

    def _on_frame(self, rec: Record) -> None:
        try:
            frame = Frame.from_dict(rec.value)
            result = self.processor.process(frame, rec.seq)
        except (MessageError, FrameError) as exc:
            # A bad frame is counted and skipped; the node goes on with the next one.
            self.frames_failed += 1
            log.warning("aiip %s/%s: frame %d rejected: %s", self.uav, self.cam, rec.seq, exc)
        else:
            if result.dropped:  # no measures and no view: no negative information either
                self.frames_dropped[result.dropped] = self.frames_dropped.get(result.dropped, 0) + 1
            else:
                self._publish(result)
        finally:
            if self.barrier is not None:
                self.barrier.processed(rec.key, rec.seq)

    def _publish(self, result: FrameResult) -> None:
        with self._lock:
            seq_m = self.bb.write(self.measures_key, result.measures.to_dict(), self._control)
            seq_v = self.bb.write(self.view_key, result.view.to_dict(), self._control)
            self.frames_processed += 1
            self._last_t = result.measures.t
            if self._observing:
                self._stabilize(result)
        if self.barrier is not None:
            self.barrier.wrote(self.measures_key, seq_m)
            self.barrier.wrote(self.view_key, seq_v)
        if self.on_result is not None:
            self.on_result(result)

    def _ack_loop(self) -> None:
        """Acknowledge each step once its frames are processed; a frame lost on the (best
        effort) bulk channel is given up after ``lost_frame_timeout`` wall seconds."""
        assert self.barrier is not None
        k = 0
        waiting_since: float | None = None
        while not self._stop.is_set():
            if not self.barrier.wait(k, timeout=0.2):
                if self.barrier.upstream_step() >= k:
                    waiting_since = waiting_since or time.monotonic()
                    if time.monotonic() - waiting_since < self.lost_frame_timeout:
                        continue
                    log.warning("aiip %s/%s: step %d frame lost, going on", self.uav, self.cam, k)
                else:
                    continue
            waiting_since = None
            self.barrier.ack(k, self.barrier.upstream_time() or self._last_t)
            k += 1

    def stats(self) -> dict[str, Any]:
        """Frames processed, rejected (malformed) and dropped by reason (summary.json's
        ``frames``)."""
        return {
            "processed": self.frames_processed,
            "failed": self.frames_failed,
            "dropped": dict(self.frames_dropped),
        }

    def stop(self) -> None:
        if self.frames_dropped:
            log.info("aiip %s/%s: frames dropped %s", self.uav, self.cam, self.frames_dropped)
        self._stop.set()
        for w in (self._watch, getattr(self, "_task_watch", None)):
            if w is not None:
                w.close()
        if self._acker is not None:
            self._acker.join(timeout=2.0)
        if self.barrier is not None:
            self.barrier.close()
