"""Blackboard records as Foxglove messages: what ``recording.mcap`` and the live view show.

Each record of the mission becomes up to two messages on one :class:`foxglove.Context`:

- the raw record, unchanged (topic = its key, message encoding ``msgpack``, data = the wire
  envelope of docs/blackboard.md, schema ``comets.blackboard.Envelope`` given as a JSON schema of
  the envelope's fields), which ``comets replay`` reads back;
- a well-known Foxglove message (protobuf, schemas from ``foxglove-sdk``) for what Foxglove
  draws: vehicle poses as ``LocationFix`` (``/uav/<uav>/fix``, WGS84 via the scenario's UTM
  zone) and ``FrameTransform`` (``/tf``, frame ``world`` = the local ENU frame → ``<uav>``),
  camera frames as ``CompressedImage`` (``/uav/<uav>/cam/<cam>/image``), DACLE's alarms as a
  ``SceneUpdate`` with each alarm's 3σ ellipsoid and a label (``/dacle/alarms``), its fire grid
  as a ``Grid`` (``/dacle/grid``), and events and tasks as ``Log`` (``/dacle/events``,
  ``/control/tasks``).

Log time is the record's sensing time ``t`` (simulated mission seconds) after ``epoch_ns``, the
mission's start (UTC); records without a ``t`` (none of the mission's do) take the latest
sensing time seen. The sinks (an MCAP file, a WebSocket server) are attached to the context by
:mod:`deploy.recording`. foxglove-sdk was chosen because it is Foxglove's own maintained SDK: the
schemas, the MCAP writer and the WebSocket server are one implementation that Foxglove opens.
"""

from __future__ import annotations

import json
import math
from typing import Any

import foxglove
import numpy as np
from foxglove import channels as fch
from foxglove import messages as fm
from pyproj import Transformer

from blackboard.codec import encode
from comets_core.frames import rotation_world_body
from comets_core.messages import unpack_covariance
from deploy.geojson import utm_epsg

#: Message encoding of the raw envelope channels (MCAP well-known encoding).
RAW_ENCODING = "msgpack"
#: Schema of the raw envelope channels.
ENVELOPE_SCHEMA_NAME = "comets.blackboard.Envelope"
ENVELOPE_JSON_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": ENVELOPE_SCHEMA_NAME,
    "description": "A blackboard record as it travels on the wire (docs/blackboard.md), "
    "msgpack-encoded; numpy arrays are msgpack ExtType 1 holding [dtype, shape, bytes].",
    "type": "array",
    "prefixItems": [
        {"description": "envelope version", "type": "integer"},
        {"description": "writer node name", "type": "string"},
        {"description": "writer incarnation", "type": "integer"},
        {"description": "writer start time (s since the Unix epoch)", "type": "number"},
        {"description": "writer sequence number", "type": "integer"},
        {"description": "HLC write time (s since the Unix epoch)", "type": "number"},
        {"description": "channel class 0 control, 1 telemetry, 2 bulk", "type": "integer"},
        {"description": "the value (message of comets_core.messages)"},
    ],
}
WORLD_FRAME = "world"

_STATUS_RGBA = {
    "confirmed": (0.85, 0.1, 0.1, 0.55),
    "discarded": (0.5, 0.5, 0.5, 0.35),
    "tentative": (1.0, 0.6, 0.0, 0.45),
}


def quaternion_from_matrix(R: np.ndarray) -> tuple[float, float, float, float]:
    """``(x, y, z, w)`` of a proper rotation matrix (Shepperd's method, robust near 180°).

    Examples
    --------
    >>> quaternion_from_matrix(np.eye(3))
    (0.0, 0.0, 0.0, 1.0)
    """
    R = np.asarray(R, dtype=float)
    tr = float(np.trace(R))
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        w, x = 0.25 * s, (R[2, 1] - R[1, 2]) / s
        y, z = (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1.0 + R[i, i] - R[j, j] - R[k, k], 1e-12))
        q = [0.0, 0.0, 0.0]
        q[i] = 0.25 * s
        q[j] = (R[j, i] + R[i, j]) / s
        q[k] = (R[k, i] + R[i, k]) / s
        w = (R[k, j] - R[j, k]) / s
        x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    # plain floats (the declared type), and + 0.0 turns -0.0 into 0.0
    return (float(x / n) + 0.0, float(y / n) + 0.0, float(z / n) + 0.0, float(w / n) + 0.0)


def _stamp(ns: int) -> fm.Timestamp:
    return fm.Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)


def _vec3(v: Any) -> np.ndarray | None:
    arr = np.asarray(v, dtype=float) if v is not None else None
    if arr is None or arr.shape != (3,) or not np.all(np.isfinite(arr)):
        return None
    return arr


class FoxgloveView:
    """Turns blackboard records into messages on ``context`` (module docstring).

    Parameters
    ----------
    context : foxglove.Context
        Where the channels are created; its sinks receive every message.
    epoch_ns : int
        Log time (ns since the Unix epoch) of mission time 0.
    origin_utm, utm_zone, utm_north
        The local ENU frame's origin and UTM zone (for ``LocationFix``); ``None`` zone: no fixes.
    """

    def __init__(
        self,
        context: foxglove.Context,
        epoch_ns: int,
        origin_utm: tuple[float, float] = (0.0, 0.0),
        utm_zone: int | None = None,
        utm_north: bool = True,
    ) -> None:
        self.context = context
        self.epoch_ns = int(epoch_ns)
        self.origin = (float(origin_utm[0]), float(origin_utm[1]))
        self._to_wgs84 = (
            None
            if utm_zone is None
            else Transformer.from_crs(utm_epsg(utm_zone, north=utm_north), 4326, always_xy=True)
        )
        self._schema = foxglove.Schema(
            name=ENVELOPE_SCHEMA_NAME,
            encoding="jsonschema",
            data=json.dumps(ENVELOPE_JSON_SCHEMA).encode(),
        )
        self._raw: dict[str, foxglove.Channel] = {}
        self._typed: dict[str, Any] = {}
        self.last_t = 0.0

    # ------------------------------------------------------------------ time

    def log_time(self, value: Any) -> int:
        """Log time (ns) of a record with this value: epoch + its sensing time ``t``.

        Raises ``ValueError`` for a ``t`` that is not a finite non-negative number.
        """
        t = value.get("t") if isinstance(value, dict) else None
        if t is None:
            t = self.last_t
        elif isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t):
            raise ValueError(f"t: expected a finite number, got {t!r}")
        elif t < 0:
            raise ValueError(f"t: negative sensing time {t}")
        self.last_t = max(self.last_t, float(t))
        return self.epoch_ns + int(round(float(t) * 1e9))

    # ------------------------------------------------------------------ raw

    def envelope(self, rec: Any) -> bytes:
        """The record's wire envelope (what the raw channel carries)."""
        return encode(
            writer=rec.writer,
            incarnation=rec.incarnation,
            born=rec.born,
            seq=rec.seq,
            timestamp=rec.timestamp,
            channel=int(rec.channel),
            value=rec.value,
            validate=False,  # it was validated on arrival
        )

    def log_raw(self, key: str, data: bytes, log_time: int) -> None:
        channel = self._raw.get(key)
        if channel is None:
            channel = self._raw[key] = foxglove.Channel(
                key, schema=self._schema, message_encoding=RAW_ENCODING, context=self.context
            )
        channel.log(data, log_time=log_time)

    # ------------------------------------------------------------------ typed

    def _channel(self, topic: str, cls: Any) -> Any:
        channel = self._typed.get(topic)
        if channel is None:
            channel = self._typed[topic] = cls(topic, context=self.context)
        return channel

    def log_view(self, key: str, value: Any, log_time: int) -> None:
        """The Foxglove message(s) for a record of ``key``, if it has any.

        Raises ``ValueError``/``KeyError``/``TypeError`` on a value that does not fit.
        """
        parts = key.split("/")
        if parts[0] == "uav" and len(parts) == 3 and parts[2] == "pose":
            self._pose(parts[1], value, log_time)
        elif parts[0] == "uav" and len(parts) == 5 and parts[2] == "cam" and parts[4] == "frame":
            self._frame(parts[1], parts[3], value, log_time)
        elif parts[0] == "uav" and len(parts) == 3 and parts[2] == "task":
            self._task(parts[1], value, log_time)
        elif parts[:2] == ["dacle", "alarms"] and len(parts) == 3:
            self._alarm(value, log_time)
        elif key == "dacle/grid":
            self._grid(value, log_time)
        elif key == "dacle/events":
            self._event(value, log_time)

    def _pose(self, uav: str, v: dict[str, Any], ns: int) -> None:
        pos, att = _vec3(v["position"]), _vec3(v["attitude"])
        if pos is None or att is None:
            raise ValueError("pose: position and attitude must be 3 finite numbers")
        qx, qy, qz, qw = quaternion_from_matrix(rotation_world_body(att))
        self._channel("/tf", fch.FrameTransformChannel).log(
            fm.FrameTransform(
                timestamp=_stamp(ns),
                parent_frame_id=WORLD_FRAME,
                child_frame_id=uav,
                translation=fm.Vector3(x=pos[0], y=pos[1], z=pos[2]),
                rotation=fm.Quaternion(x=qx, y=qy, z=qz, w=qw),
            ),
            log_time=ns,
        )
        if self._to_wgs84 is None:
            return
        lon, lat = self._to_wgs84.transform(pos[0] + self.origin[0], pos[1] + self.origin[1])
        # E, N, U block of POSE_STATE (the record packs C_s: comets_core.messages)
        cov = np.asarray(unpack_covariance(v["cov"], 8), dtype=float)[:3, :3]
        self._channel(f"/uav/{uav}/fix", fch.LocationFixChannel).log(
            fm.LocationFix(
                timestamp=_stamp(ns),
                frame_id=uav,
                latitude=float(lat),
                longitude=float(lon),
                altitude=float(pos[2]),  # height above the scenario DEM's vertical datum
                position_covariance=[float(x) for x in cov.ravel()],
                position_covariance_type=fm.LocationFixPositionCovarianceType.Known,
            ),
            log_time=ns,
        )

    def _frame(self, uav: str, cam: str, v: dict[str, Any], ns: int) -> None:
        jpeg = v["jpeg"]
        if not isinstance(jpeg, (bytes, bytearray)):
            raise TypeError("frame: jpeg must be bytes")
        self._channel(f"/uav/{uav}/cam/{cam}/image", fch.CompressedImageChannel).log(
            fm.CompressedImage(
                timestamp=_stamp(ns), frame_id=f"{uav}/{cam}", data=bytes(jpeg), format="jpeg"
            ),
            log_time=ns,
        )

    def _alarm(self, v: dict[str, Any], ns: int) -> None:
        pos = _vec3(v["position"])
        cov = np.asarray(v["cov"], dtype=float)
        if pos is None or cov.shape != (3, 3) or not np.all(np.isfinite(cov)):
            raise ValueError("alarm: position (3) and cov (3×3) must be finite")
        vals, vecs = np.linalg.eigh(0.5 * (cov + cov.T))
        if np.linalg.det(vecs) < 0:  # a proper rotation for the quaternion
            vecs[:, 0] = -vecs[:, 0]
        qx, qy, qz, qw = quaternion_from_matrix(vecs)
        size = 6.0 * np.sqrt(np.clip(vals, 0.0, None))  # diameters of the 3σ ellipsoid
        status = str(v.get("status", "tentative"))
        r, g, b, a = _STATUS_RGBA.get(status, (0.2, 0.2, 1.0, 0.5))
        alarm_id = int(v["id"])
        entity = fm.SceneEntity(
            timestamp=_stamp(ns),
            frame_id=WORLD_FRAME,
            id=f"alarm/{alarm_id}",
            spheres=[
                fm.SpherePrimitive(
                    pose=fm.Pose(
                        position=fm.Vector3(x=pos[0], y=pos[1], z=pos[2]),
                        orientation=fm.Quaternion(x=qx, y=qy, z=qz, w=qw),
                    ),
                    size=fm.Vector3(x=size[0], y=size[1], z=size[2]),
                    color=fm.Color(r=r, g=g, b=b, a=a),
                )
            ],
            texts=[
                fm.TextPrimitive(
                    pose=fm.Pose(
                        position=fm.Vector3(x=pos[0], y=pos[1], z=pos[2] + max(size[2], 5.0)),
                        orientation=fm.Quaternion(w=1.0),
                    ),
                    billboard=True,
                    font_size=14.0,
                    scale_invariant=True,
                    color=fm.Color(r=1.0, g=1.0, b=1.0, a=1.0),
                    text=f"alarm {alarm_id}: {status} p={float(v['p']):.2f}",
                )
            ],
        )
        self._channel("/dacle/alarms", fch.SceneUpdateChannel).log(
            fm.SceneUpdate(entities=[entity]), log_time=ns
        )

    def _grid(self, v: dict[str, Any], ns: int) -> None:
        probs = np.ascontiguousarray(np.asarray(v["probabilities"], dtype=np.float32))
        origin = np.asarray(v["origin"], dtype=float)
        res = float(v["resolution"])
        if probs.ndim != 2 or origin.shape != (2,) or not res > 0:
            raise ValueError("grid: probabilities (rows, cols), origin [E, N], resolution > 0")
        rows, cols = probs.shape
        self._channel("/dacle/grid", fch.GridChannel).log(
            fm.Grid(
                timestamp=_stamp(ns),
                frame_id=WORLD_FRAME,
                pose=fm.Pose(
                    position=fm.Vector3(x=origin[0], y=origin[1], z=0.0),
                    orientation=fm.Quaternion(w=1.0),
                ),
                column_count=cols,
                cell_size=fm.Vector2(x=res, y=res),
                row_stride=4 * cols,  # row 0 at the south edge, as the grid's y axis
                cell_stride=4,
                fields=[
                    fm.PackedElementField(
                        name="probability", offset=0, type=fm.PackedElementFieldNumericType.Float32
                    )
                ],
                data=probs.astype("<f4").tobytes(),
            ),
            log_time=ns,
        )

    def _event(self, v: dict[str, Any], ns: int) -> None:
        kind = str(v["type"])
        pos = np.asarray(v.get("position", [math.nan] * 3), dtype=float).ravel()
        where = ", ".join(f"{x:.1f}" for x in pos[:3])
        level = fm.LogLevel.Warning if kind in ("new", "confirmed") else fm.LogLevel.Info
        self._channel("/dacle/events", fch.LogChannel).log(
            fm.Log(
                timestamp=_stamp(ns),
                level=level,
                message=f"alarm {v['alarm']} {kind}: p={float(v['p']):.2f} at E, N, H {where} m",
                name="dacle",
            ),
            log_time=ns,
        )

    def _task(self, uav: str, v: dict[str, Any], ns: int) -> None:
        target = v.get("target")
        aim = "" if target is None else " at " + ", ".join(f"{float(x):.1f}" for x in target)
        alarm = v.get("alarm")
        about = "" if alarm is None else f" (alarm {alarm})"
        self._channel("/control/tasks", fch.LogChannel).log(
            fm.Log(
                timestamp=_stamp(ns),
                level=fm.LogLevel.Info,
                message=f"{uav}: {v['kind']}{about}{aim}",
                name="control",
            ),
            log_time=ns,
        )
