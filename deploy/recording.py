"""``recording.mcap``: every blackboard record of a run, replayable and readable by MCAP tools.

One MCAP channel per slot key (topic = the key relative to ``comets/<mission>/``), message
encoding ``msgpack`` (MCAP registry) with no schema; each message's data is the record exactly
as it travels on the wire (the blackboard envelope of docs/blackboard.md), ``log_time`` its HLC
timestamp and ``sequence`` its writer sequence number. Replaying decodes the envelopes with the
blackboard codec, so a replayed record is validated exactly as a live one.
"""

from __future__ import annotations

import struct
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

from mcap.reader import make_reader
from mcap.writer import Writer

from blackboard import CHANNEL_COUNT, Board, Record, WatchHandle
from blackboard.codec import Envelope, decode, encode

MESSAGE_ENCODING = "msgpack"


class McapRecorder:
    """Write records (``blackboard.Record``) to an MCAP file; thread-safe."""

    def __init__(self, path: str | Path, *, metadata: dict[str, str] | None = None) -> None:
        self.path = Path(path)
        self._stream: BinaryIO = open(self.path, "wb")  # noqa: SIM115 (closed in close())
        self._writer = Writer(self._stream)
        self._writer.start(profile="", library="comets-ps")
        if metadata:
            self._writer.add_metadata("mission", {k: str(v) for k, v in metadata.items()})
        self._channels: dict[str, int] = {}
        self._lock = threading.Lock()
        self._watch: WatchHandle | None = None
        self.count = 0
        self.bytes_by_channel = [0] * CHANNEL_COUNT  # wire bytes per channel class
        self.closed = False

    def record(self, rec: Record) -> None:
        data = encode(
            writer=rec.writer,
            incarnation=rec.incarnation,
            born=rec.born,
            seq=rec.seq,
            timestamp=rec.timestamp,
            channel=int(rec.channel),
            value=rec.value,
            validate=False,  # it was validated on arrival
        )
        with self._lock:
            if self.closed:
                return
            channel_id = self._channels.get(rec.key)
            if channel_id is None:
                channel_id = self._writer.register_channel(
                    topic=rec.key, message_encoding=MESSAGE_ENCODING, schema_id=0
                )
                self._channels[rec.key] = channel_id
            stamp = int(rec.timestamp * 1e9)
            self._writer.add_message(
                channel_id, log_time=stamp, data=data, publish_time=stamp, sequence=rec.seq
            )
            self.count += 1
            if 0 <= int(rec.channel) < len(self.bytes_by_channel):
                self.bytes_by_channel[int(rec.channel)] += len(data)

    def attach(self, bb: Board, keyexpr: str = "**") -> McapRecorder:
        """Record everything ``bb`` sees on ``keyexpr`` from now on."""
        self._watch = bb.watch(keyexpr, self.record)
        return self

    def close(self) -> None:
        if self._watch is not None:
            self._watch.close()
        with self._lock:
            if self.closed:
                return
            self.closed = True
            self._writer.finish()
            self._stream.close()


def read_recording(path: str | Path) -> Iterator[tuple[str, Envelope]]:
    """``(key, envelope)`` of every record in ``path``, in log-time order.

    Raises ``ValueError`` naming the file and message when a record does not decode.
    """
    from mcap.exceptions import McapError

    with open(path, "rb") as stream:
        try:
            reader = make_reader(stream)
            messages = reader.iter_messages(log_time_order=True)
            for _schema, channel, message in messages:
                if channel.message_encoding != MESSAGE_ENCODING:
                    continue
                try:
                    yield channel.topic, decode(message.data)
                except ValueError as exc:
                    raise ValueError(
                        f"{path}: record {message.sequence} on {channel.topic!r} is invalid: {exc}"
                    ) from None
        except (McapError, struct.error, OSError, EOFError, KeyError, IndexError) as exc:
            # a damaged file: the mcap reader's own errors, or a length running past the end
            raise ValueError(f"{path}: not a readable MCAP recording ({exc})") from None
