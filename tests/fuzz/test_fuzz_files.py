"""Fuzzing the file and image decoders: JPEG frames (aiip.pipeline.decode_frame), MCAP
recordings (deploy.recording.read_recording, what ``comets replay`` reads), mission files,
scenario files and Zenoh json5 configurations. Damaged input gives one error of the decoder's
documented type with a message, never a crash or another exception."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.fuzz import samples
from tests.fuzz.conftest import EXAMPLES
from tests.fuzz.mutate import damaged, feed

REPO = Path(__file__).resolve().parents[2]
JPEG = samples.jpeg()
FEW = max(20, EXAMPLES // 3)  # decoders that touch files or run OpenCV


@given(damaged(JPEG))
def test_jpeg_frames(data):
    import dataclasses

    from aiip.pipeline import FrameError, decode_frame

    feed("jpeg frame")
    frame = dataclasses.replace(samples.frame(), jpeg=data)
    try:
        img = decode_frame(frame)
    except FrameError as exc:
        assert "JPEG" in str(exc) or "camera says" in str(exc)
    else:
        assert img.shape == (48, 64, 3) and img.dtype == np.uint8


def test_jpeg_claiming_a_huge_image_is_refused_before_decoding():
    """A 65535×65535 header (12 GiB decoded) must not be decoded at all."""
    import dataclasses

    from aiip.pipeline import FrameError, decode_frame

    data = bytearray(JPEG)
    sof = data.find(b"\xff\xc0")
    assert sof > 0
    data[sof + 5 : sof + 9] = b"\xff\xff\xff\xff"  # height, width
    with pytest.raises(FrameError):
        decode_frame(dataclasses.replace(samples.frame(), jpeg=bytes(data)))


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> bytes:
    from deploy.recording import McapRecorder

    class Rec:
        def __init__(self, key, value, seq):
            self.key, self.value, self.writer, self.seq = key, value, "dacle", seq
            self.incarnation, self.born, self.timestamp, self.channel = 7, 1.7e9, 1.7e9 + seq, 0

    path = tmp_path_factory.mktemp("mcap") / "r.mcap"
    rec = McapRecorder(path, metadata={"scenario": "small"})
    for i in range(1, 6):
        rec.record(Rec(f"dacle/alarms/{i}", {"id": i, "p": 0.5}, i))
    rec.close()
    return path.read_bytes()


@settings(max_examples=FEW)
@given(data=st.data())
def test_mcap_recordings(recording, data):
    from deploy.recording import read_recording

    blob = data.draw(damaged(recording))
    feed("mcap recording")
    with tempfile.NamedTemporaryFile(suffix=".mcap") as f:
        f.write(blob)
        f.flush()
        try:
            for key, env in read_recording(f.name):
                assert isinstance(key, str) and isinstance(env.writer, str)
        except ValueError as exc:
            assert str(exc)


MISSION = (REPO / "deploy" / "missions" / "lousa.toml").read_bytes()
SCENARIO = (REPO / "tests" / "deploy" / "data" / "small.toml").read_bytes()


@settings(max_examples=FEW)
@given(damaged(MISSION))
def test_mission_files(data):
    from deploy.mission_file import MissionFileError, load_mission_file

    feed("mission file")
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "m.toml"
        p.write_bytes(data)
        try:
            load_mission_file(p)
        except MissionFileError as exc:
            assert str(p) in str(exc)


@settings(max_examples=FEW)
@given(damaged(SCENARIO))
def test_scenario_files(data):
    from uav_sim.scenario import ScenarioError, load_scenario

    feed("scenario file")
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "s.toml"
        p.write_bytes(data)
        try:
            load_scenario(p)
        except ScenarioError as exc:
            assert str(exc)


ZENOH = [(REPO / "deploy" / "zenoh" / n).read_bytes() for n in ("router.json5", "uav-client.json5")]


@settings(max_examples=FEW)
@given(st.sampled_from(ZENOH).flatmap(damaged))
def test_zenoh_configs(data):
    from deploy.zenoh_config import ConfigFileError, load_zenoh_config

    feed("zenoh config")
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "z.json5"
        p.write_bytes(data)
        try:
            load_zenoh_config(p)
        except ConfigFileError as exc:
            assert str(p) in str(exc)


@pytest.mark.parametrize("cmd", [["router", "--duration", "1"], ["node", "dacle"]])
def test_a_bad_zenoh_config_is_one_line_and_exit_2(tmp_path, cmd):
    import subprocess
    import sys

    bad = tmp_path / "bad.json5"
    bad.write_text("garbage {")
    argv = [sys.executable, "-m", "deploy", *cmd, "--config", str(bad)]
    res = subprocess.run(
        [*argv, "--connect", "tcp/127.0.0.1:1"], capture_output=True, text=True, timeout=60
    )
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and str(bad) in lines[0] and "Traceback" not in res.stderr
