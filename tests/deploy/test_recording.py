"""recording.mcap: Foxglove channels with schemas, raw envelopes for replay, bad records refused,
and the same channels served live over the Foxglove WebSocket protocol."""

from __future__ import annotations

import asyncio
import base64
import json
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from comets_core.messages import Alarm, Event, Grid, Pose
from deploy.foxglove_view import ENVELOPE_SCHEMA_NAME
from deploy.recording import McapRecorder, RecordingError, read_metadata, read_recording
from tests.deploy import foxglove_client
from uav_sim.scenario import Area

AREA = Area(29, True, 564627.0, 4443961.0, -100.0, 100.0, -100.0, 100.0)
EPOCH = 1_700_000_000 * 10**9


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


def _jpeg() -> bytes:
    ok, buf = cv2.imencode(".jpg", np.full((24, 32, 3), 90, np.uint8))
    assert ok
    return buf.tobytes()


def mission_records() -> list[FakeRecord]:
    """One record of every kind Foxglove draws, plus one it does not (progress)."""
    pose = Pose(
        t=1.2,
        uav="marvin",
        position=np.array([10.0, 20.0, 350.0]),
        attitude=np.array([0.0, 0.0, 0.5]),
        pan=0.0,
        tilt=-0.3,
        cov=np.eye(8) * 0.25,
    ).to_dict()
    frame = {"t": 2.0, "uav": "heliv", "cam": "ir", "jpeg": _jpeg()}
    cov = np.diag([4.0, 1.0, 9.0])
    alarm = Alarm(3, 5.0, np.array([12.0, -4.0, 200.0]), cov, 0.95, "confirmed", ("heliv/ir",), 7)
    grid = Grid(4.0, np.array([-100.0, -100.0]), 10.0, np.full((20, 20), 0.5, np.float32))
    event = Event(5.0, "confirmed", 3, np.array([12.0, -4.0, 200.0]), 0.95)
    task = {"t": 5.0, "uav": "heliv", "kind": "goto_view", "target": [12.0, -4.0, 200.0]}
    values = [
        ("uav/marvin/pose", pose, 1),
        ("uav/heliv/cam/ir/frame", frame, 2),
        ("dacle/alarms/3", alarm.to_dict(), 0),
        ("dacle/grid", grid.to_dict(), 1),
        ("dacle/events", event.to_dict(), 0),
        ("uav/heliv/task", task, 0),
        ("progress/dacle", {"step": 5, "t": 5.0, "outputs": {}}, 0),
    ]
    return [
        FakeRecord(key, value, key.split("/")[1], i + 1, 1e9 + i, ch, 7, 1e9 - 1)
        for i, (key, value, ch) in enumerate(values)
    ]


EXPECTED_TYPED = {
    "/tf": "foxglove.FrameTransform",
    "/uav/marvin/fix": "foxglove.LocationFix",
    "/uav/heliv/cam/ir/image": "foxglove.CompressedImage",
    "/dacle/alarms": "foxglove.SceneUpdate",
    "/dacle/grid": "foxglove.Grid",
    "/dacle/events": "foxglove.Log",
    "/control/tasks": "foxglove.Log",
}


@pytest.fixture
def recording(tmp_path: Path) -> Path:
    path = tmp_path / "r.mcap"
    rec = McapRecorder(path, metadata={"scenario": "small"}, area=AREA, epoch_ns=EPOCH)
    for r in mission_records():
        assert rec.record(r)
    rec.close()
    assert rec.count == 7 and rec.refused == 0 and rec.unviewed == 0
    return path


def test_every_channel_has_a_schema_and_a_known_encoding(recording: Path) -> None:
    with open(recording, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    topics = {c.topic: c for c in summary.channels.values()}
    raw = {r.key for r in mission_records()}
    assert set(topics) == raw | set(EXPECTED_TYPED)
    for topic, channel in topics.items():
        schema = summary.schemas.get(channel.schema_id)
        assert schema is not None and schema.data, topic
        if topic in raw:
            assert channel.message_encoding == "msgpack"
            assert (schema.name, schema.encoding) == (ENVELOPE_SCHEMA_NAME, "jsonschema")
            json.loads(schema.data)  # a real JSON schema
        else:
            assert channel.message_encoding == "protobuf" and schema.encoding == "protobuf"
            assert schema.name == EXPECTED_TYPED[topic]


def test_typed_messages_decode_with_their_schemas(recording: Path) -> None:
    with open(recording, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        decoded = {
            ch.topic: (msg.log_time, proto)
            for _s, ch, msg, proto in reader.iter_decoded_messages(
                topics=list(EXPECTED_TYPED), log_time_order=True
            )
        }
    assert set(decoded) == set(EXPECTED_TYPED)
    t_fix, fix = decoded["/uav/marvin/fix"]
    assert t_fix == EPOCH + 1_200_000_000  # log time = sensing time after the epoch
    assert fix.latitude == pytest.approx(40.1437, abs=1e-3)
    assert fix.longitude == pytest.approx(-8.2412, abs=1e-3)
    assert list(fix.position_covariance)[0] == pytest.approx(0.25)
    _, tf = decoded["/tf"]
    assert (tf.parent_frame_id, tf.child_frame_id) == ("world", "marvin")
    assert tf.rotation.z == pytest.approx(np.sin(0.25)) and tf.translation.z == 350.0
    _, image = decoded["/uav/heliv/cam/ir/image"]
    assert (
        image.format == "jpeg" and cv2.imdecode(np.frombuffer(image.data, np.uint8), 0) is not None
    )
    _, scene = decoded["/dacle/alarms"]
    sphere = scene.entities[0].spheres[0]
    # 3σ ellipsoid: diameters 6σ along the covariance's axes (σ = 1, 2, 3 m)
    assert sorted([sphere.size.x, sphere.size.y, sphere.size.z]) == pytest.approx([6, 12, 18])
    assert "confirmed" in scene.entities[0].texts[0].text
    _, grid = decoded["/dacle/grid"]
    assert grid.column_count == 20 and len(grid.data) == 20 * 20 * 4
    assert struct.unpack_from("<f", grid.data)[0] == pytest.approx(0.5)
    _, log = decoded["/dacle/events"]
    assert "alarm 3 confirmed" in log.message


def test_raw_envelopes_round_trip_in_arrival_order(recording: Path) -> None:
    out = list(read_recording(recording))
    assert [k for k, _ in out] == [r.key for r in mission_records()]
    env = dict(out)["dacle/alarms/3"]
    assert env.writer == "alarms" and env.seq == 3 and env.incarnation == 7
    np.testing.assert_array_equal(env.value["cov"], np.diag([4.0, 1.0, 9.0]))
    meta = read_metadata(recording)
    assert meta["scenario"] == "small" and meta["utm_zone"] == "29N"
    assert meta["sim_epoch_ns"] == str(EPOCH) and "sensing time" in meta["log_time"]


def test_bad_records_are_refused_and_counted(tmp_path: Path) -> None:
    path = tmp_path / "bad.mcap"
    rec = McapRecorder(path, area=AREA, epoch_ns=EPOCH)
    good = mission_records()[0]
    bad = [
        FakeRecord("uav/marvin/pose", {"t": -1.0}, "marvin", 1, 1e9, 1, 7, 1e9),  # before epoch
        FakeRecord("uav/marvin/pose", {"t": float("nan")}, "marvin", 2, 1e9, 1, 7, 1e9),
        FakeRecord(
            "clock",
            {"t": 1.0},
            "sim",
            3,
            1e9,
            1,
            7,
            1e9,
        ),
        FakeRecord("x", object(), "sim", 4, 1e9, 1, 7, 1e9),  # cannot be encoded
    ]
    bad[2] = FakeRecord("uav/marvin/pose", {"t": 1.0, "position": [1, 2]}, "m", 3, 1e9, 1, 7, 1e9)
    assert rec.record(good)
    assert [rec.record(b) for b in bad] == [False, False, True, False]
    rec.close()
    # the pose with a bad position is kept raw (replay sees it) but has no Foxglove message
    assert rec.count == 2 and rec.refused == 3 and rec.unviewed == 1
    assert [k for k, _ in read_recording(path)] == ["uav/marvin/pose"] * 2


def test_damaged_files_are_named(tmp_path: Path, recording: Path) -> None:
    text = tmp_path / "README.md"
    text.write_text("# not a recording\n")
    with pytest.raises(RecordingError, match="README.md: not a readable MCAP file"):
        list(read_recording(text))
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(recording.read_bytes()[: recording.stat().st_size // 2])
    with pytest.raises(RecordingError, match="cut.mcap"):
        list(read_recording(cut))
    with pytest.raises(RecordingError, match="cannot open"):
        list(read_recording(tmp_path / "missing.mcap"))


def test_corrupt_record_is_named(tmp_path: Path) -> None:
    from mcap.writer import Writer

    path = tmp_path / "bad.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        ch = w.register_channel(topic="x/y", message_encoding="msgpack", schema_id=0)
        w.add_message(ch, log_time=1, data=b"\x93\x01", publish_time=1, sequence=5)
        w.finish()
    with pytest.raises(RecordingError, match="message 0 on 'x/y' is invalid"):
        list(read_recording(path))


# ---------------------------------------------------------------------------------- live view


async def _live_client(port: int, recorder: McapRecorder) -> dict[str, Any]:
    """Connect as Foxglove does, subscribe to every channel, collect the first messages."""
    ws = await foxglove_client.connect(port, 10)
    async with ws:
        client = foxglove_client.Subscriber(ws)
        server_info = None
        # the server advertises the channels that exist; the records come after we subscribe
        for r in mission_records():
            recorder.record(r)
        while len(client.channels) < 14:
            msg = json.loads(await client.recv(10))
            if msg["op"] == "serverInfo":
                server_info = msg
        await client.subscribe(list(client.channels))
        await asyncio.sleep(0.3)
        got: dict[str, tuple[dict[str, Any], bytes]] = {}
        for _ in range(20):  # a subscription the server refused is taken again: log anew
            if len(got) == len(client.channels):
                break
            for r in mission_records():  # now with subscribers
                recorder.record(r)
            try:
                while len(got) < len(client.channels):
                    data = await client.recv(0.5)
                    if isinstance(data, bytes) and data[0] == 0x01:  # MessageData
                        sub_id, _t = struct.unpack_from("<IQ", data, 1)
                        channel = client.by_subscription[sub_id]
                        got.setdefault(channel["topic"], (channel, data[13:]))
            except asyncio.TimeoutError:
                continue
        return {"server_info": server_info, "got": got}


def test_live_view_serves_the_same_channels_with_schemas() -> None:
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    recorder = McapRecorder(None, area=AREA, epoch_ns=EPOCH, live_port=0)
    try:
        port = recorder.live_port
        assert port and port > 0
        result = asyncio.run(_live_client(port, recorder))
    finally:
        recorder.close()
    got = result["got"]
    assert set(got) == {r.key for r in mission_records()} | set(EXPECTED_TYPED)
    for topic, (channel, payload) in got.items():
        if topic in EXPECTED_TYPED:
            assert channel["encoding"] == "protobuf" and channel["schemaEncoding"] == "protobuf"
            assert channel["schemaName"] == EXPECTED_TYPED[topic]
            # decode the payload with the schema the server advertised, as Foxglove does
            fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
            pool = descriptor_pool.DescriptorPool()
            for fd in fds.file:
                pool.Add(fd)
            cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))
            msg = cls.FromString(payload)
            if topic == "/uav/marvin/fix":
                assert msg.latitude == pytest.approx(40.1437, abs=1e-3)
        else:
            assert channel["encoding"] == "msgpack"
            assert channel["schemaName"] == ENVELOPE_SCHEMA_NAME
            json.loads(channel["schema"])
            from blackboard.codec import decode

            assert decode(payload).writer == topic.split("/")[1]
