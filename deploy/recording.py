"""``recording.mcap`` and the live view: every blackboard record of a run, for Foxglove and replay.

:class:`McapRecorder` feeds each record to a :class:`deploy.foxglove_view.FoxgloveView` on its
own ``foxglove.Context``; the context's sinks are the MCAP file (``foxglove.open_mcap``) and,
with ``live_port``, a Foxglove WebSocket server on localhost (``foxglove.start_server``), so the
file and the live view carry the same channels. Every channel has a schema: the raw envelope
channels (topic = key relative to ``comets/<mission>/``, encoding ``msgpack``, schema
``comets.blackboard.Envelope``) that ``comets replay`` reads, and the Foxglove channels
(protobuf) that Foxglove draws. Log time is the record's sensing time after the mission's start
(stated in the ``mission`` metadata record, with the local frame's origin and UTM zone).

A record the recorder cannot take (a negative or non-finite sensing time, a value that cannot be
encoded) is refused and counted in :attr:`McapRecorder.refused`; one whose value does not fit its
Foxglove message is kept raw and counted in :attr:`McapRecorder.unviewed`. Nothing is raised: a
monitor must not stop the mission.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import foxglove
from mcap.reader import make_reader

from blackboard import CHANNEL_COUNT, Board, Record, WatchHandle
from blackboard.codec import Envelope, decode
from deploy.foxglove_view import RAW_ENCODING, FoxgloveView

log = logging.getLogger(__name__)

MESSAGE_ENCODING = RAW_ENCODING


class McapRecorder:
    """Record blackboard records (``blackboard.Record``) to ``path`` and/or serve them live.

    Parameters
    ----------
    path
        str or Path or None
        The MCAP file to write (must not exist); ``None``: no file (live view only).
    metadata : dict, optional
        Written as the ``mission`` metadata record, with the time base added.
    area
        uav_sim.scenario.Area, optional
        The local frame's UTM origin and zone, for ``LocationFix`` (none without it).
    live_port : int, optional
        Serve a Foxglove WebSocket on ``127.0.0.1:live_port`` (0: any free port, see
        :attr:`live_port`).
    """

    def __init__(
        self,
        path: str | Path | None,
        *,
        metadata: dict[str, str] | None = None,
        area: Any = None,
        live_port: int | None = None,
        epoch_ns: int | None = None,
    ) -> None:
        self.path = None if path is None else Path(path)
        self.context = foxglove.Context()
        # log time 0 = the start of the mission (whole seconds of UTC)
        self.epoch_ns = int(epoch_ns if epoch_ns is not None else time.time() // 1 * 1e9)
        zone = None if area is None else int(area.utm_zone)
        origin = (0.0, 0.0) if area is None else (float(area.origin_e), float(area.origin_n))
        north = True if area is None else bool(area.utm_north)
        self.view = FoxgloveView(self.context, self.epoch_ns, origin, zone, north)
        self._writer: Any = None
        self._server: Any = None
        if self.path is not None:
            self._writer = foxglove.open_mcap(self.path, context=self.context)
            meta = {k: str(v) for k, v in (metadata or {}).items()}
            meta.update(
                {
                    "log_time": "sim_epoch_ns + sensing time t of the record (simulated s)",
                    "sim_epoch_ns": str(self.epoch_ns),
                    "sim_epoch_utc": time.strftime(
                        "%Y-%m-%dT%H:%M:%SZ", time.gmtime(self.epoch_ns / 1e9)
                    ),
                    "frame": "world = local ENU metres from local_origin_utm",
                }
            )
            if area is not None:
                meta["local_origin_utm"] = f"{origin[0]} {origin[1]}"
                meta["utm_zone"] = f"{zone}{'N' if north else 'S'}"
            self._writer.write_metadata("mission", meta)
        if live_port is not None:
            try:
                self._server = foxglove.start_server(
                    name="comets-ps", host="127.0.0.1", port=int(live_port), context=self.context
                )
            except RuntimeError as exc:  # FoxgloveError: the port is taken, most often
                if self._writer is not None:
                    self._writer.close()
                raise OSError(f"live view on 127.0.0.1:{live_port}: {exc}") from None
        self._lock = threading.Lock()
        self._watches: list[WatchHandle] = []
        self.count = 0
        self.refused = 0  # records not recorded at all
        self.unviewed = 0  # records kept raw whose Foxglove message could not be made
        self.bytes_by_channel = [0] * CHANNEL_COUNT  # wire bytes per channel class
        self.closed = False

    @property
    def live_port(self) -> int | None:
        """The live server's port (``None`` without a live view)."""
        return None if self._server is None else int(self._server.port)

    def record(self, rec: Record) -> bool:
        """Log one record; ``False`` (and :attr:`refused` + 1) if it was refused."""
        try:
            data = self.view.envelope(rec)
            stamp = self.view.log_time(rec.value)
        except Exception as exc:  # noqa: BLE001 - any bad record is refused, never raised
            return self._refuse(rec, exc)
        with self._lock:
            if self.closed:
                return False
            try:
                self.view.log_raw(rec.key, data, stamp)
            except Exception as exc:  # noqa: BLE001
                return self._refuse(rec, exc)
            self.count += 1
            if 0 <= int(rec.channel) < len(self.bytes_by_channel):
                self.bytes_by_channel[int(rec.channel)] += len(data)
            try:
                self.view.log_view(rec.key, rec.value, stamp)
            except Exception as exc:  # noqa: BLE001 - the raw record is kept; the view is not
                self.unviewed += 1
                if self.unviewed <= 5:
                    log.warning("recorder: no Foxglove message for %s: %s", rec.key, exc)
        return True

    def _refuse(self, rec: Any, exc: Exception) -> bool:
        self.refused += 1
        if self.refused <= 5:
            log.warning("recorder: refused %s: %s", getattr(rec, "key", "?"), exc)
        return False

    def attach(self, bb: Board, keyexpr: str = "**") -> McapRecorder:
        """Record everything ``bb`` sees on ``keyexpr`` from now on."""
        self._watches.append(bb.watch(keyexpr, self.record))  # may be called per key family
        return self

    def close(self) -> None:
        for w in self._watches:
            w.close()
        self._watches.clear()
        with self._lock:
            if self.closed:
                return
            self.closed = True
            if self._writer is not None:
                self._writer.close()
            if self._server is not None:
                self._server.stop()


class RecordingError(ValueError):
    """A recording that cannot be read: the message names the file (and the record)."""


def read_recording(path: str | Path) -> Iterator[tuple[str, Envelope]]:
    """``(key, envelope)`` of every raw record in ``path``, in recording (arrival) order.

    Arrival order, not log-time order, is what ``comets replay`` needs: the lockstep's progress
    records fall between the records of consecutive steps only in the order they arrived.
    Raises :class:`RecordingError` naming the file when it is not a readable MCAP file or a
    record does not decode.
    """
    try:
        stream = open(path, "rb")  # noqa: SIM115 (closed below)
    except OSError as exc:
        raise RecordingError(f"{path}: cannot open: {exc.strerror}") from None
    with stream:
        try:
            messages = make_reader(stream).iter_messages(log_time_order=False)
            for index, (_schema, channel, message) in enumerate(messages):
                if channel.message_encoding != MESSAGE_ENCODING:
                    continue
                try:
                    yield channel.topic, decode(message.data)
                except ValueError as exc:
                    raise RecordingError(
                        f"{path}: message {index} on {channel.topic!r} is invalid: {exc}"
                    ) from None
        except RecordingError:
            raise
        except Exception as exc:  # noqa: BLE001 - McapError, struct.error, EOF: a damaged file
            raise RecordingError(f"{path}: not a readable MCAP file ({_describe(exc)})") from None


def read_metadata(path: str | Path, name: str = "mission") -> dict[str, str]:
    """The ``name`` metadata record of a recording (empty if it has none).

    Raises :class:`RecordingError` naming the file when it is not a readable MCAP file.
    """
    try:
        with open(path, "rb") as stream:
            for meta in make_reader(stream).iter_metadata():
                if meta.name == name:
                    return dict(meta.metadata)
    except OSError as exc:
        raise RecordingError(f"{path}: cannot open: {exc.strerror}") from None
    except Exception as exc:  # noqa: BLE001 - any damage: one line naming the file
        raise RecordingError(f"{path}: not a readable MCAP file ({_describe(exc)})") from None
    return {}


def _describe(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__
