"""MCAP recordings round-trip blackboard records and are readable by the mcap reader."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from deploy.recording import McapRecorder, read_recording


@dataclass
class FakeRecord:  # the fields of blackboard.Record the recorder uses
    key: str
    value: Any
    writer: str
    seq: int
    timestamp: float
    channel: int
    incarnation: int
    born: float


def test_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    rec = McapRecorder(path, metadata={"scenario": "lousa"})
    cov = np.eye(3) * 2.0
    rec.record(FakeRecord("dacle/alarms/1", {"p": 0.5, "cov": cov}, "dacle", 1, 100.0, 0, 7, 99.0))
    rec.record(FakeRecord("uav/marvin/pose", {"t": 1.0}, "marvin", 1, 99.5, 1, 8, 99.0))
    rec.close()
    assert rec.count == 2 and rec.bytes_by_channel[0] > 0 and rec.bytes_by_channel[1] > 0
    out = list(read_recording(path))
    assert [k for k, _ in out] == ["uav/marvin/pose", "dacle/alarms/1"]  # log-time order
    env = out[1][1]
    assert env.writer == "dacle" and env.seq == 1 and env.incarnation == 7
    np.testing.assert_array_equal(env.value["cov"], cov)
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics.message_count == 2
    topics = {c.topic for c in summary.channels.values()}
    assert topics == {"dacle/alarms/1", "uav/marvin/pose"}


def test_corrupt_record_is_named(tmp_path: Path) -> None:
    from mcap.writer import Writer

    path = tmp_path / "bad.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        ch = w.register_channel(topic="x/y", message_encoding="msgpack", schema_id=0)
        w.add_message(ch, log_time=1, data=b"\x93\x01", publish_time=1, sequence=5)
        w.finish()
    with pytest.raises(ValueError, match="record 5 on 'x/y' is invalid"):
        list(read_recording(path))
