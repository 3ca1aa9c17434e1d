"""One valid instance of every message type (comets_core/messages.py), a JPEG frame, and a
valid record of each sample layout: the seeds the fuzz tests damage."""

from __future__ import annotations

import time

import cv2
import numpy as np

from blackboard import codec
from comets_core import messages as m


def camera(kind: str = "visual", w: int = 64, h: int = 48) -> m.CameraInfo:
    K = np.array([[50.0, 0.0, w / 2], [0.0, 50.0, h / 2], [0.0, 0.0, 1.0]])
    return m.CameraInfo(kind=kind, width=w, height=h, K=K, dist=np.zeros(5))


def pose() -> m.Pose:
    return m.Pose(
        t=1.5,
        uav="heliv",
        position=np.array([10.0, 20.0, 230.0]),
        attitude=np.zeros(3),
        pan=0.1,
        tilt=-0.8,
        cov=np.eye(8) * 0.01,
    )


def jpeg(w: int = 64, h: int = 48) -> bytes:
    rng = np.random.default_rng(0)
    img = rng.integers(0, 255, (h, w, 3), dtype=np.uint8)
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 80])
    assert ok
    return buf.tobytes()


def frame() -> m.Frame:
    return m.Frame(1.5, "heliv", "visual", jpeg(), 80, camera(), pose())


def all_messages() -> dict[str, tuple[type, dict]]:
    """name → (message class, a valid ``to_dict()``)."""
    cov3 = np.eye(3) * 4.0
    fm = m.FireMeasure(np.array([1.0, 2.0, 3.0]), cov3, np.array([5.0, 6.0]), 12.0)
    objs = {
        "Pose": pose(),
        "FireSensorReading": m.FireSensorReading(
            1.0, "marvin", 0.7, True, np.array([0.0, 0.0, 100.0]), 0.1, -1.0, 80.0, 0.3, 0.2, cov3
        ),
        "CameraInfo": camera(),
        "Frame": frame(),
        "FireMeasure": fm,
        "Measures": m.Measures(1.0, "heliv", "ir", 3, 0.9, 0.05, (fm,)),
        "View": m.View(
            1.0,
            "heliv",
            "ir",
            3,
            camera("ir"),
            np.array([0.0, 0.0, 200.0]),
            np.eye(3),
            300.0,
            0.9,
            0.05,
        ),
        "Alarm": m.Alarm(
            1, 2.0, np.array([1.0, 2.0, 3.0]), cov3, 0.6, "tentative", ("heliv/ir",), 2
        ),
        "Event": m.Event(2.0, "detected", 1, np.array([1.0, 2.0, 3.0]), 0.6),
        "Task": m.Task(2.0, "heliv", "goto_view", np.array([[1.0, 2.0, 3.0]]), np.zeros(3), 1),
        "Grid": m.Grid(2.0, np.zeros(2), 1.0, np.full((4, 5), 0.1)),
    }
    out = {}
    for name, obj in objs.items():
        d = obj.to_dict()
        type(obj).from_dict(d)  # the seed itself is valid
        out[name] = (type(obj), d)
    return out


def record(value=None, *, writer: str = "dacle", seq: int = 1) -> bytes:
    now = time.time()
    return codec.encode(
        writer=writer,
        incarnation=12345,
        born=now - 10,
        seq=seq,
        timestamp=now,
        channel=0,
        value={"status": "tentative", "p": 0.4, "cov": np.eye(3)} if value is None else value,
    )


def batch() -> bytes:
    now = time.time()
    entries = [[i, now + i * 1e-4, {"i": i, "x": [1.0, 2.0]}] for i in range(1, 6)]
    return codec.pack_checked(codec.new_packer(), [1, "dacle", 12345, now - 10, 0, entries])


def blob() -> tuple[bytes, bytes]:
    """(attachment, payload) of a blob record."""
    prefix = codec.record_prefix("heliv", 12345, time.time() - 10)
    return codec.pack_blob_head(prefix, 1, time.time(), 2), b"\xff\xd8" + b"x" * 5000
