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
from comets_core.messages import Frame, FrameAck, MessageError, Task, register_checks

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
    ack_frames
        acknowledge each valid frame as it arrives, on ``aiip/<uav>/<cam>/frame_ack``
        (control): the vehicle's adaptive image channel measures its goodput and delay from
        these (free-running missions, paper §2.2). Frames are then processed by a worker
        thread from a one-frame box (a fresher frame replaces one not yet taken, counted
        ``replaced``), so the acknowledgement never waits for the processing.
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
        ack_frames: bool = False,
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
        self.ack_frames = bool(ack_frames)
        self.ack_key = keys.aiip_frame_ack(uav, cam)
        self.frames_received = 0
        self.bytes_received = 0
        self.frames_processed = 0
        self.frames_failed = 0
        self.frames_dropped: dict[str, int] = {}  # by reason (aiip.pose_quality)
        self._lock = threading.Lock()
        self._watch = None
        self._acker: threading.Thread | None = None
        self._stop = threading.Event()
        self._last_t = 0.0
        self._box: tuple[Frame, int] | None = None  # ack_frames: the frame waiting
        self._box_ready = threading.Condition()
        self._worker: threading.Thread | None = None
        self.frames_replaced = 0
        self.stabilizer_restarts = 0
        self._stab_shape: tuple[int, ...] | None = None

    def start(self) -> AiipNode:
        # its slots taken before the first frame: readers find a new writer only after a few
        # milliseconds, and what it sent before could be lost (blackboard.Blackboard.claim)
        for key, channel in (
            (self.measures_key, self._control),
            (self.view_key, self._control),
            (self.stabilized_key, self._bulk),
        ):
            self.bb.claim(key, channel)
        register_checks(self.bb, (self.task_key, self.frame_key))  # invalid ones never arrive
        self._task_watch = self.bb.watch(self.task_key, self._on_task)
        if self.ack_frames:
            self._watch = self.bb.watch(self.frame_key, self._on_arrival, maxsize=self.frame_queue)
            self._worker = threading.Thread(
                target=self._work, name=f"aiip-{self.uav}-{self.cam}-frames", daemon=True
            )
            self._worker.start()
        else:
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
                self._stab_shape = None
            self._observing = observing

    def _stabilize(self, result: FrameResult) -> None:
        """Register the frame to the observation's reference and publish it (§3.3). A frame
        of another size than the reference (the image channel changed its resolution or
        region) starts a new reference."""
        assert self._stabilizer is not None
        shape = tuple(result.image.shape[:2])
        if self._stab_shape is not None and self._stab_shape != shape:
            self._stabilizer = Stabilizer()
            self.stabilizer_restarts += 1
        self._stab_shape = shape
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

    def _on_arrival(self, rec: Record) -> None:
        """ack_frames: acknowledge the frame at once, leave it for the worker."""
        try:
            frame = Frame.from_dict(rec.value)
        except MessageError as exc:
            self.frames_failed += 1
            log.warning("aiip %s/%s: frame %d rejected: %s", self.uav, self.cam, rec.seq, exc)
            return
        self.frames_received += 1
        self.bytes_received += len(frame.jpeg)
        ack = FrameAck(frame.t, self.uav, self.cam, int(rec.seq), len(frame.jpeg))
        self.bb.write(self.ack_key, ack.to_dict(), self._control)
        with self._box_ready:
            if self._box is not None:
                self.frames_replaced += 1
            self._box = (frame, int(rec.seq))
            self._box_ready.notify()

    def _work(self) -> None:
        while not self._stop.is_set():
            with self._box_ready:
                if self._box is None:
                    self._box_ready.wait(0.2)
                if self._box is None:
                    continue
                (frame, seq), self._box = self._box, None
            try:
                result = self.processor.process(frame, seq)
            except FrameError as exc:
                self.frames_failed += 1
                log.warning("aiip %s/%s: frame %d rejected: %s", self.uav, self.cam, seq, exc)
                continue
            except Exception:  # noqa: BLE001 - the worker must go on with the next frame
                self.frames_failed += 1
                log.exception("aiip %s/%s: frame %d failed", self.uav, self.cam, seq)
                continue
            if result.dropped:
                self.frames_dropped[result.dropped] = self.frames_dropped.get(result.dropped, 0) + 1
            else:
                self._publish(result)

    def _on_frame(self, rec: Record) -> None:
        try:
            frame = Frame.from_dict(rec.value)
            self.frames_received += 1
            self.bytes_received += len(frame.jpeg)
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
                self.barrier.processed(rec.key, rec.seq, rec.incarnation)

    def _publish(self, result: FrameResult) -> None:
        with self._lock:
            seq_m = self.bb.write(self.measures_key, result.measures.to_dict(), self._control)
            seq_v = self.bb.write(self.view_key, result.view.to_dict(), self._control)
            self.frames_processed += 1
            self._last_t = result.measures.t
            if self._observing:
                self._stabilize(result)
        if self.barrier is not None:
            self.barrier.wrote(self.measures_key, seq_m, self.bb.incarnation)
            self.barrier.wrote(self.view_key, seq_v, self.bb.incarnation)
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
        """Frames received (valid, and their JPEG bytes), processed, rejected (malformed) and
        dropped by reason (summary.json's ``frames``)."""
        return {
            "received": self.frames_received,
            "bytes_received": self.bytes_received,
            "processed": self.frames_processed,
            "replaced": self.frames_replaced,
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
        if self._worker is not None:
            self._worker.join(timeout=5.0)
        if self.barrier is not None:
            self.barrier.close()
