"""Vehicle and control-centre nodes: uav_sim's only contact with the blackboard (docs/sim.md).

:class:`SimulationNode` runs a :class:`~uav_sim.world.World` and publishes what each vehicle
senses *through that vehicle's own blackboard node* (one writer per slot, as the key space
says): ``uav/<uav>/pose`` (telemetry), ``uav/<uav>/firesensor`` (control),
``uav/<uav>/cam/<cam>/frame`` (bulk). Each vehicle obeys ``uav/<uav>/task``. The simulation time
goes on the ``clock`` slot (``{"t": s, "speed": factor}``) from a separate ``sim`` node. The
speed factor is a real-time multiple (1.0: real time, 10.0: ten times faster) or ``None``: as
fast as the consumers keep up — after publishing frames the simulator waits (bounded) until the
AIIP views of those cameras (``aiip/<uav>/<cam>/view``) have caught up with the frame times.
A vehicle can be made to leave (:meth:`SimulationNode.drop_vehicle`): it stops and its node
closes, so its liveliness token disappears.

With a :class:`comets_core.lockstep.StepBarrier` on both nodes (simulated missions) the loop
runs in lockstep instead: the simulator computes step ``k`` only once the control centre has
acknowledged step ``k - 1`` (so the tasks it obeys were decided from everything sensed until
then), and the control centre handles the events of a step only once all of that step's poses
and events have arrived. The outcome then depends on the seed alone.

:class:`ControlCentreNode` wraps :class:`~uav_sim.control_centre.ControlCentre`: it watches
``dacle/events`` and the poses, follows vehicle liveliness and writes the tasks.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from typing import Any

from blackboard import Board, Channel, Record, WatchHandle
from comets_core import keys
from comets_core.lockstep import ProgressReporter, StepBarrier
from comets_core.messages import (
    Alarm,
    ChannelCommand,
    ChannelStatus,
    Event,
    Frame,
    FrameAck,
    MessageError,
    Pose,
    Task,
    register_checks,
)
from uav_sim.control_centre import ControlCentre
from uav_sim.frame_encoding import encode_to_budget
from uav_sim.image_channel import ImageChannel
from uav_sim.world import RawFrame, Sensed, World

log = logging.getLogger(__name__)


class SimulationNode:
    """Publish a running world on the blackboard (module docstring).

    Parameters
    ----------
    world : the world to run.
    boards : an open :class:`blackboard.Blackboard` per vehicle name (the vehicle's node).
    clock_board : the simulator's own node, writer of ``clock`` (unless ``write_clock`` is
        false: when each vehicle runs in its own process only one of them writes it).
    speed : real-time multiple, or ``None`` for as fast as the consumers keep up.
    step : simulated seconds per loop iteration.
    sync_timeout : wall seconds to wait for consumers in ``speed=None`` mode.
    channels : free-running only: an adaptive image channel per ``(uav, cam)``
        (:mod:`uav_sim.image_channel`). Those cameras' frames go out when their channel lets
        them, cut, scaled and compressed to its budget; the node follows the AIIP's
        acknowledgements (``aiip/<uav>/<cam>/frame_ack``) and the control centre's commands
        (``control/channel/<uav>/<cam>``) and writes the channel's state on
        ``uav/<uav>/cam/<cam>/channel`` when it changes. Times are the vehicle's mission clock
        (``speed`` × wall time since the start), the clock the links are scaled to.
    """

    def __init__(
        self,
        world: World,
        boards: dict[str, Board],
        clock_board: Board,
        *,
        speed: float | None = 1.0,
        step: float = 0.2,
        sync_timeout: float = 2.0,
        barrier: StepBarrier | ProgressReporter | None = None,
        write_clock: bool = True,
        channels: dict[tuple[str, str], ImageChannel] | None = None,
    ) -> None:
        missing = {n for n, v in world.vehicles.items() if v.active} - set(boards)
        if missing:
            raise ValueError(f"no blackboard node for vehicle(s) {', '.join(sorted(missing))}")
        if speed is not None and not speed > 0:
            raise ValueError(f"speed must be positive or None, got {speed}")
        if not step > 0:
            raise ValueError(f"step must be positive, got {step}")
        self.world = world
        self.boards = dict(boards)
        self.clock_board = clock_board
        self.speed = speed
        self.step_s = step
        self.sync_timeout = sync_timeout
        self.barrier = barrier
        self.write_clock = write_clock  # one writer per slot: one simulator process writes it
        self.stop_at: float | None = None  # mission time at which to stop stepping
        self._tasks: queue.Queue[Task] = queue.Queue()
        self._watches: list[WatchHandle] = []
        self._views: dict[tuple[str, str], Any] = {}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self.published = {"pose": 0, "firesensor": 0, "frame": 0}
        self.rejected_tasks = 0
        self.channels = dict(channels or {})
        if self.channels and speed is None:
            raise ValueError("image channels need a free-running speed (a real-time multiple)")
        self._channel_state: dict[tuple[str, str], str] = {}
        self._clock0: tuple[float, float] | None = None  # (wall, mission) at the loop's start

    # ------------------------------------------------------------------ life cycle

    def start(self) -> SimulationNode:
        self._claim_outputs()
        for uav, bb in self.boards.items():
            register_checks(bb, (keys.uav_task(uav),))  # invalid tasks never arrive
            self._watches.append(bb.watch(keys.uav_task(uav), self._on_task))
        for (uav, cam), channel in self.channels.items():
            bb = self.boards[uav]
            ack_key, cmd_key = keys.aiip_frame_ack(uav, cam), keys.control_channel(uav, cam)
            register_checks(bb, (ack_key, cmd_key))
            self.world.frame_gates[(uav, cam)] = channel.may_send
            self._watches.append(bb.watch(ack_key, self._on_ack))
            self._watches.append(bb.watch(cmd_key, self._on_channel_command))
        if self.speed is None and self.barrier is None:
            for uav, v in self.world.vehicles.items():
                for cam in v.model.cameras:
                    self._views[(uav, cam.name)] = self.clock_board.replicate(
                        keys.aiip_view(uav, cam.name)
                    )
        self._stop.clear()
        self._thread = threading.Thread(target=self._loop, name="uav-sim", daemon=True)
        self._thread.start()
        return self

    def halt(self) -> None:
        """Stop stepping but keep listening: tasks written while the others finish the last
        step still reach the vehicles (and are counted as delivered)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)

    def stop(self) -> None:
        self.halt()
        for w in self._watches + list(self._views.values()):
            try:
                w.close()
            except Exception as exc:  # noqa: BLE001 - closing must not raise
                log.debug("watch close: %s", exc)
        self._watches.clear()
        self._views.clear()

    def __enter__(self) -> SimulationNode:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def drop_vehicle(self, uav: str) -> None:
        """Fault injection: the vehicle stops and its node leaves the mission."""
        with self._lock:
            self.world.set_active(uav, False)
            bb = self.boards.pop(uav, None)
        if bb is not None:
            bb.close()

    # ------------------------------------------------------------------ inputs

    def _on_task(self, rec: Record) -> None:
        try:
            self._tasks.put(Task.from_dict(rec.value))
        except MessageError as exc:
            self.rejected_tasks += 1
            log.warning("rejected task on %s from %s: %s", rec.key, rec.writer, exc)
        finally:  # queued (or rejected) before the step that must obey it may start
            if self.barrier is not None:
                self.barrier.processed(rec.key, rec.seq, rec.incarnation)

    def mission_now(self) -> float:
        """The vehicle's mission clock: ``speed`` × wall seconds since the loop started (the
        world's own time before that)."""
        if self._clock0 is None or self.speed is None:
            return self.world.t
        wall0, t0 = self._clock0
        return t0 + (time.monotonic() - wall0) * self.speed

    def _on_ack(self, rec: Record) -> None:
        try:
            ack = FrameAck.from_dict(rec.value)
        except MessageError as exc:
            log.warning("rejected frame ack from %s: %s", rec.writer, exc)
            return
        now = self.mission_now()  # on arrival: not after waiting for a step to finish
        channel = self.channels.get((ack.uav, ack.cam))
        if channel is not None:
            with self._lock:
                channel.acked(ack.t, now)

    def _on_channel_command(self, rec: Record) -> None:
        try:
            cmd = ChannelCommand.from_dict(rec.value)
        except MessageError as exc:
            log.warning("rejected channel command from %s: %s", rec.writer, exc)
            return
        channel = self.channels.get((cmd.uav, cmd.cam))
        if channel is not None:
            with self._lock:
                channel.set_max_period(cmd.max_period, self.mission_now())
            log.info("%s/%s: frames may be %.1f s apart", cmd.uav, cmd.cam, cmd.max_period)

    def stats(self) -> dict[str, Any]:
        """What it published and, per camera behind an image channel, the channel's report
        (summary.json's ``image_channel``)."""
        with self._lock:
            now = self.mission_now()
            chans = {f"{u}/{c}": ch.report(now) for (u, c), ch in sorted(self.channels.items())}
        return {"published": dict(self.published), "image_channel": chans}

    def _claim_outputs(self) -> None:
        """Every slot this node writes, claimed before the first step: readers take a few
        milliseconds to find a new writer, and a pose or frame sent before that could be lost
        (:meth:`blackboard.Blackboard.claim`), which in lockstep would change the run."""
        for uav, bb in self.boards.items():
            vehicle = self.world.vehicles.get(uav)
            if vehicle is None:
                continue
            bb.claim(keys.uav_pose(uav), Channel.TELEMETRY)
            if vehicle.model.fire_sensor is not None:
                bb.claim(keys.uav_firesensor(uav), Channel.CONTROL)
            for cam in vehicle.model.cameras:
                bb.claim(keys.uav_frame(uav, cam.name), Channel.BULK)
        if self.write_clock:
            self.clock_board.claim(keys.CLOCK, Channel.TELEMETRY)

    # ------------------------------------------------------------------ loop

    def step_once(self) -> Sensed:
        """Apply pending tasks, advance one step and publish (also usable without the thread)."""
        with self._lock:
            while True:
                try:
                    task = self._tasks.get_nowait()
                except queue.Empty:
                    break
                if task.uav in self.world.vehicles and self.world.vehicles[task.uav].active:
                    self.world.set_task(task)
            now = self.mission_now()
            for channel in self.channels.values():
                channel.expire(now)
            sensed = self.world.step(self.step_s)
            self._publish(sensed)
        return sensed

    def _loop(self) -> None:
        start_wall = time.monotonic()
        start_sim = self.world.t
        self._clock0 = (start_wall, start_sim)
        step = 0
        if self.barrier is not None:
            self.barrier.ack(step, self.world.t)
        while not self._stop.is_set():
            if self.stop_at is not None and self.world.t >= self.stop_at - 1e-9:
                self._stop.wait(0.02)  # the mission's end: no further step
                continue
            if self.barrier is not None:
                if not self.barrier.wait(step, timeout=0.2):
                    continue
                step += 1
            try:
                sensed = self.step_once()
                if self.write_clock:
                    self.clock_board.write(
                        keys.CLOCK,
                        {"t": self.world.t, "speed": self.speed or 0.0},
                        Channel.TELEMETRY,
                    )
            except Exception:  # a node must go on: log and keep the loop alive
                log.exception("simulation step failed")
                if self.barrier is not None:  # the step still ends, or the loop would stall
                    self.barrier.ack(step, self.world.t)
                time.sleep(0.05)
                continue
            if self.barrier is not None:
                self.barrier.ack(step, self.world.t)
            if self.speed is None:
                if self.barrier is None:
                    self._wait_for_consumers(sensed)
            else:
                due = start_wall + (self.world.t - start_sim) / self.speed
                delay = due - time.monotonic()
                if delay > 0:
                    self._stop.wait(delay)

    def _wait_for_consumers(self, sensed: Sensed) -> None:
        """Block (bounded) until the AIIP views of the cameras just published caught up."""
        latest: dict[tuple[str, str], float] = {}
        for f in sensed.frames:
            latest[(f.uav, f.cam)] = f.t
        deadline = time.monotonic() + self.sync_timeout
        for key, t in latest.items():
            if self.clock_board.read(keys.aiip_view(*key)) is None:
                continue  # no consumer for this camera (yet): nobody to wait for
            while time.monotonic() < deadline and not self._stop.is_set():
                rec = self.clock_board.read(keys.aiip_view(*key))
                vt = rec.value.get("t") if rec is not None and isinstance(rec.value, dict) else None
                if isinstance(vt, (int, float)) and vt >= t - 1e-6:
                    break
                time.sleep(0.002)

    def _wrote(self, bb: Board, key: str, seq: int) -> None:
        if self.barrier is not None:
            self.barrier.wrote(key, seq, bb.incarnation)

    def _publish(self, sensed: Sensed) -> None:
        # a vehicle's poses (and readings) of one step go as one burst, one sample: a router's
        # per-source rate limit (deploy/ratelimit.py) would otherwise pass only the first of
        # records written within microseconds, and the control centre, which follows the
        # search path pose by pose, would miss positions
        for uav, values in _per_vehicle(sensed.poses, lambda p: p.to_dict(truth=False)):
            bb = self.boards.get(uav)
            if bb is not None:
                key = keys.uav_pose(uav)
                self._wrote(bb, key, bb.write_many(key, values, Channel.TELEMETRY)[-1])
                self.published["pose"] += len(values)
        for uav, values in _per_vehicle(sensed.readings, lambda r: r.to_dict()):
            bb = self.boards.get(uav)
            if bb is not None:
                key = keys.uav_firesensor(uav)
                self._wrote(bb, key, bb.write_many(key, values, Channel.CONTROL)[-1])
                self.published["firesensor"] += len(values)
        for f in sensed.frames:
            bb = self.boards.get(f.uav)
            if bb is not None:
                self._wrote(
                    bb,
                    keys.uav_frame(f.uav, f.cam),
                    bb.write(keys.uav_frame(f.uav, f.cam), f.to_dict(), Channel.BULK),
                )
                self.published["frame"] += 1
        for raw in sensed.raw_frames:
            self._send_raw(raw)

    def _send_raw(self, raw: RawFrame) -> None:
        """A frame through its image channel: the best rung that fits the channel's budget."""
        bb = self.boards.get(raw.uav)
        channel = self.channels[(raw.uav, raw.cam)]
        if bb is None:
            return
        enc = encode_to_budget(
            raw.image, raw.camera, channel.rungs(raw.tracking), channel.frame_budget()
        )
        frame = Frame(
            t=raw.t,
            uav=raw.uav,
            cam=raw.cam,
            jpeg=enc.jpeg,
            quality=enc.rung.quality,
            camera=enc.camera,
            pose=raw.pose,
        )
        key = keys.uav_frame(raw.uav, raw.cam)
        # without the simulator's truth (mask PNG, true pose): ~600 B a frame that no AIIP
        # reads, as much as a floor-quality JPEG on a modem
        self._wrote(bb, key, bb.write(key, frame.to_dict(truth=False), Channel.BULK))
        self.published["frame"] += 1
        now = self.mission_now()
        channel.sent(raw.t, now, enc.nbytes, enc.rung)
        if self._channel_state.get((raw.uav, raw.cam)) != channel.state:
            self._channel_state[(raw.uav, raw.cam)] = channel.state
            g = channel.goodput()
            status = ChannelStatus(
                t=now,
                uav=raw.uav,
                cam=raw.cam,
                state=channel.state,
                quality=enc.rung.quality,
                scale=enc.rung.scale,
                crop=enc.rung.crop,
                period=channel.period,
                floor=channel.config.floor,
                goodput=0.0 if g is None else g,
                delay_p95=channel.delay_p95(),
            )
            bb.write(keys.uav_channel(raw.uav, raw.cam), status.to_dict(), Channel.CONTROL)
            log.info(
                "%s/%s image channel %s: q%d scale %.2f crop %.2f period %.1f s, %.0f B/s",
                raw.uav,
                raw.cam,
                channel.state,
                enc.rung.quality,
                enc.rung.scale,
                enc.rung.crop,
                channel.period,
                status.goodput,
            )


class ControlCentreNode:
    """The control centre on the blackboard: DACLE events, DACLE's alarm records (their
    probabilities: :meth:`ControlCentre.on_alarm`) and liveliness in, tasks out.

    ``vehicle_types`` maps vehicle node names to their types; other nodes' liveliness is
    ignored. ``start_after`` wall seconds (waiting for first poses) before the search starts.
    """

    def __init__(
        self,
        bb: Board,
        centre: ControlCentre,
        *,
        start_after: float = 0.5,
        barrier: StepBarrier | None = None,
    ) -> None:
        self.bb = bb
        self.centre = centre
        self.start_after = start_after
        self.barrier = barrier
        self._lock = threading.Lock()
        self._watches: list[Any] = []
        self._pending: list[tuple[float, int, Event]] = []  # lockstep: events of the step
        self._poses: list[Pose] = []  # lockstep: poses of the step
        self._alarms: list[Alarm] = []  # lockstep: alarm records of the step
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.sent: list[Task] = []
        self.errors = 0
        self.channel_states: dict[str, str] = {}
        self.channel_commands: list[ChannelCommand] = []

    def _now(self) -> float:
        if self.barrier is not None:
            return self.barrier.upstream_time() or 0.0
        rec = self.bb.read(keys.CLOCK)
        if rec is not None and isinstance(rec.value, dict):
            t = rec.value.get("t")
            if isinstance(t, (int, float)):
                return float(t)
        return 0.0

    def start(self) -> ControlCentreNode:
        self._watches.append(self.bb.replicate(keys.CLOCK))
        alarms = keys.dacle_alarm("*")
        register_checks(self.bb, ("uav/*/pose", keys.DACLE_EVENTS, alarms))  # invalid: never in
        self._watches.append(self.bb.watch("uav/*/pose", self._on_pose))
        self._watches.append(self.bb.watch(alarms, self._on_alarm))
        deadline = time.monotonic() + (self.start_after if self.barrier is None else 0.0)
        while time.monotonic() < deadline and len(self.centre.positions) < len(self.centre.present):
            time.sleep(0.02)
        with self._lock:
            self._send(self.centre.start(self._now()))
        self._watches.append(self.bb.watch(keys.DACLE_EVENTS, self._on_event))
        if self.barrier is None:  # free-running: the image channels report their state
            register_checks(self.bb, ("uav/*/cam/*/channel",))
            self._watches.append(self.bb.watch("uav/*/cam/*/channel", self._on_channel))
        self.bb.on_nodes(self._on_node)
        if self.barrier is not None:
            self._stop.clear()
            self._thread = threading.Thread(target=self._ack_loop, name="cc-ack", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        for w in self._watches:
            try:
                w.close()
            except Exception as exc:  # noqa: BLE001
                log.debug("watch close: %s", exc)
        self._watches.clear()
        if self.barrier is not None:
            self.barrier.close()

    def _ack_loop(self) -> None:
        """Lockstep: once step ``k``'s poses and events are all in, act on its events (in
        sensing-time order) and acknowledge, declaring the tasks written."""
        k = 0
        while not self._stop.is_set():
            if not self.barrier.wait(k, timeout=0.2):
                continue
            with self._lock:
                # the step's alarm probabilities, then its poses, in a fixed order: a sweep that
                # ends plans with every vehicle's position of this step, whichever vehicle's
                # record came in first, and a viewpoint's progress is judged on this step's p
                alarms, self._alarms = sorted(self._alarms, key=lambda a: (a.t, a.id)), []
                for alarm in alarms:
                    self.centre.on_alarm(alarm.id, alarm.p)
                poses, self._poses = sorted(self._poses, key=lambda p: (p.t, p.uav)), []
                for pose in poses:
                    self._send(self.centre.on_pose(pose))
                pending, self._pending = sorted(self._pending, key=lambda x: x[:2]), []
                for _, _, event in pending:
                    try:
                        self._send(self.centre.on_event(event))
                    except Exception:  # noqa: BLE001 - the loop must go on
                        self.errors += 1
                        log.exception("control centre failed on %s", event)
            self.barrier.ack(k, self._now())
            k += 1

    def __enter__(self) -> ControlCentreNode:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _send(self, tasks: list[Task]) -> None:
        for task in tasks:
            key = keys.uav_task(task.uav)
            seq = self.bb.write(key, task.to_dict(), Channel.CONTROL)
            if self.barrier is not None:
                self.barrier.wrote(key, seq, self.bb.incarnation)
            self.sent.append(task)

    def _on_pose(self, rec: Record) -> None:
        # free-running: tasks when a sweep_first sweep ends
        self._take(rec, Pose, lambda p: self._send(self.centre.on_pose(p)), self._poses)

    def _on_alarm(self, rec: Record) -> None:
        self._take(rec, Alarm, lambda a: self.centre.on_alarm(a.id, a.p), self._alarms)

    def _take(self, rec: Record, message: Any, act: Any, step: list[Any]) -> None:
        """Decode one record as ``message``: act on it now (free-running) or keep it in
        ``step`` for the end of the lockstep step (:meth:`_ack_loop`); always mark it
        processed for the barrier, a bad one too."""
        try:
            value = message.from_dict(rec.value)
            with self._lock:
                if self.barrier is None:
                    act(value)
                else:
                    step.append(value)
        except MessageError:
            self.errors += 1
        finally:
            if self.barrier is not None:
                self.barrier.processed(rec.key, rec.seq, rec.incarnation)

    def _on_event(self, rec: Record) -> None:
        try:
            event = Event.from_dict(rec.value)
        except MessageError as exc:
            self.errors += 1
            log.warning("rejected event from %s: %s", rec.writer, exc)
            if self.barrier is not None:
                self.barrier.processed(rec.key, rec.seq, rec.incarnation)
            return
        with self._lock:
            if self.barrier is None:
                self._send(self.centre.on_event(event))
            else:  # acted on at the end of the step (_ack_loop)
                self._pending.append((event.t, rec.seq, event))
        if self.barrier is not None:
            self.barrier.processed(rec.key, rec.seq, rec.incarnation)

    def _on_channel(self, rec: Record) -> None:
        try:
            status = ChannelStatus.from_dict(rec.value)
        except MessageError as exc:
            self.errors += 1
            log.warning("rejected channel status from %s: %s", rec.writer, exc)
            return
        self.channel_states[f"{status.uav}/{status.cam}"] = status.state
        with self._lock:
            commands = self.centre.on_channel(status)
        for cmd in commands:
            self.bb.write(keys.control_channel(cmd.uav, cmd.cam), cmd.to_dict(), Channel.CONTROL)
            self.channel_commands.append(cmd)
            log.info("%s/%s: frames may be %.1f s apart", cmd.uav, cmd.cam, cmd.max_period)

    def stats(self) -> dict[str, Any]:
        """Tasks sent, rejected records, and the image channels' last states and the rate
        commands sent for them (summary.json's ``image_channel``)."""
        return {
            "tasks": len(self.sent),
            "errors": self.errors,
            "channel_states": dict(self.channel_states),
            "channel_commands": [c.to_dict() for c in self.channel_commands],
        }

    def _on_node(self, event: str, node: str) -> None:
        if node not in self.centre.types:
            return
        with self._lock:
            self._send(self.centre.on_vehicle(event, node, self._now()))


def _per_vehicle(items: list[Any], to_dict: Callable[[Any], dict]) -> list[tuple[str, list]]:
    """``items`` (each with a ``uav``) as ``(uav, [to_dict(item), ...])`` per vehicle, in the
    order of each vehicle's first item, each vehicle's own order kept."""
    out: dict[str, list] = {}
    for item in items:
        out.setdefault(item.uav, []).append(to_dict(item))
    return list(out.items())
