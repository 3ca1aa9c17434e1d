"""The application's message types: what travels in each slot of :mod:`comets_core.keys`.

Every message is a frozen dataclass with ``to_dict()`` (plain Python + numpy arrays, ready for
the blackboard codec) and ``from_dict(d)``, which validates and raises :class:`MessageError`
naming the field that is wrong (missing, wrong shape, not finite, covariance not symmetric
positive-definite). Units are SI, angles in radians, positions in the mission's local
east-north-up frame (metres from the UTM origin), times in seconds of mission time (the time the
data was *sensed*).

Covariance layout of a pose, ``C_s`` (8×8): ``[E, N, U, roll, pitch, yaw, pan, tilt]``.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from blackboard.keys import key_matches
from comets_core.validation import CovarianceError, check_covariance

if TYPE_CHECKING:
    from blackboard import Board

POSE_STATE = ("E", "N", "U", "roll", "pitch", "yaw", "pan", "tilt")
ALARM_STATUSES = ("tentative", "confirmed", "discarded", "merged")
EVENT_TYPES = ("detected", "confirmed", "discarded", "relocated", "merged")
TASK_KINDS = ("idle", "search", "hold", "goto_view", "observe", "overview")
CAMERA_KINDS = ("visual", "ir", "photo")
CHANNEL_STATES = ("ok", "adapting", "cannot_carry")


class MessageError(ValueError):
    """A message field is missing or invalid; the text names the field and the reason."""


# --------------------------------------------------------------------------- validation helpers


def _get(d: dict[str, Any], name: str) -> Any:
    if not isinstance(d, dict):
        raise MessageError(f"expected a mapping, got {type(d).__name__}")
    if name not in d:
        raise MessageError(f"missing field {name!r}")
    return d[name]


def finite_float(value: Any, name: str) -> float:
    """``value`` as a finite float, or :class:`MessageError` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise MessageError(f"{name}: expected a number, got {type(value).__name__}")
    out = float(value)
    if not math.isfinite(out):
        raise MessageError(f"{name}: not finite ({out})")
    return out


def probability(value: Any, name: str) -> float:
    """A finite float in [0, 1]."""
    out = finite_float(value, name)
    if not 0.0 <= out <= 1.0:
        raise MessageError(f"{name}: probability {out} outside [0, 1]")
    return out


def vector(value: Any, n: int, name: str) -> np.ndarray:
    """A finite float64 vector of length ``n``."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise MessageError(f"{name}: not numeric ({exc})") from None
    if arr.shape != (n,):
        raise MessageError(f"{name}: expected shape ({n},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise MessageError(f"{name}: contains NaN or infinity")
    return arr


def matrix(value: Any, shape: tuple[int, ...], name: str) -> np.ndarray:
    """A finite float64 array of the given shape (``-1`` matches any length)."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise MessageError(f"{name}: not numeric ({exc})") from None
    if arr.ndim != len(shape) or any(
        s not in (-1, a) for s, a in zip(shape, arr.shape, strict=False)
    ):
        raise MessageError(f"{name}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise MessageError(f"{name}: contains NaN or infinity")
    return arr


def pack_covariance(cov: np.ndarray) -> np.ndarray:
    """A covariance as it travels, without loss: its diagonal when everything else is zero,
    else its upper triangle row by row (:func:`unpack_covariance` reverses it).

    >>> pack_covariance(np.diag([1.0, 4.0])).tolist(), pack_covariance(np.ones((2, 2))).tolist()
    ([1.0, 4.0], [1.0, 1.0, 1.0])
    """
    c = np.asarray(cov, dtype=np.float64)
    d = np.diag(c)
    if not np.any(c - np.diag(d)):
        return d.copy()
    return c[np.triu_indices(c.shape[0])]


def unpack_covariance(value: Any, n: int) -> Any:
    """The ``n×n`` matrix of a packed covariance (:func:`pack_covariance`): a vector of ``n``
    is its diagonal, of ``n(n+1)/2`` its upper triangle; anything else is returned as is."""
    if isinstance(value, (list, tuple, np.ndarray)):
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            return value
        if arr.ndim == 1 and arr.size == n:
            return np.diag(arr)
        if arr.ndim == 1 and arr.size == n * (n + 1) // 2:
            full = np.zeros((n, n))
            full[np.triu_indices(n)] = arr
            return full + np.triu(full, 1).T
    return value


def covariance(value: Any, n: int, name: str) -> np.ndarray:
    """A symmetric positive-definite ``n×n`` covariance (:func:`~comets_core.validation.\
check_covariance`), given in full or packed (:func:`pack_covariance`)."""
    try:
        return check_covariance(unpack_covariance(value, n), n, name)
    except CovarianceError as exc:
        raise MessageError(str(exc)) from None


def text(value: Any, name: str, choices: tuple[str, ...] | None = None) -> str:
    if not isinstance(value, str) or not value:
        raise MessageError(f"{name}: expected a non-empty string")
    if choices is not None and value not in choices:
        raise MessageError(f"{name}: {value!r} not one of {', '.join(choices)}")
    return value


# --------------------------------------------------------------------------------- messages


@dataclass(frozen=True)
class Pose:
    """``uav/<uav>/pose`` (telemetry): the navigation estimate with its covariance C_s.

    ``true_*`` fields carry the simulator's ground truth (for evaluation only; a real vehicle
    leaves them ``None``); no perception code may read them.

    ``to_dict()`` packs ``cov`` without loss (:func:`pack_covariance`: the diagonal of a
    diagonal C_s, 8 numbers instead of 64); ``to_dict(truth=False)`` leaves the truth out (the
    vehicle's ``uav/<uav>/pose`` record: nobody reads it there, and it crosses the air link).
    """

    t: float
    uav: str
    position: np.ndarray  # [E, N, U] m
    attitude: np.ndarray  # [roll, pitch, yaw] rad (DESIGN §4, comets_core.frames)
    pan: float  # rad, gimbal encoder
    tilt: float  # rad, gimbal encoder
    cov: np.ndarray  # 8×8 over POSE_STATE
    true_position: np.ndarray | None = None
    true_attitude: np.ndarray | None = None
    true_pan: float | None = None
    true_tilt: float | None = None

    def to_dict(self, truth: bool = True) -> dict[str, Any]:
        d = {
            "t": self.t,
            "uav": self.uav,
            "position": self.position,
            "attitude": self.attitude,
            "pan": self.pan,
            "tilt": self.tilt,
            "cov": pack_covariance(self.cov),
        }
        if truth and self.true_position is not None:
            d["true_position"] = self.true_position
            d["true_attitude"] = self.true_attitude
            d["true_pan"] = self.true_pan
            d["true_tilt"] = self.true_tilt
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Pose:
        truth: dict[str, Any] = {}
        if isinstance(d, dict) and d.get("true_position") is not None:
            truth = {
                "true_position": vector(_get(d, "true_position"), 3, "true_position"),
                "true_attitude": vector(_get(d, "true_attitude"), 3, "true_attitude"),
                "true_pan": finite_float(_get(d, "true_pan"), "true_pan"),
                "true_tilt": finite_float(_get(d, "true_tilt"), "true_tilt"),
            }
        return cls(
            t=finite_float(_get(d, "t"), "t"),
            uav=text(_get(d, "uav"), "uav"),
            position=vector(_get(d, "position"), 3, "position"),
            attitude=vector(_get(d, "attitude"), 3, "attitude"),
            pan=finite_float(_get(d, "pan"), "pan"),
            tilt=finite_float(_get(d, "tilt"), "tilt"),
            cov=covariance(_get(d, "cov"), 8, "cov"),
            **truth,
        )


@dataclass(frozen=True)
class FireSensorReading:
    """``uav/<uav>/firesensor`` (control: every reading is fused, none may drop).

    The sensor's field of view (paper §4.1.2): a cone of ``max_range`` metres around the axis
    given by ``yaw``/``pitch`` (world frame, rad; pitch < 0 looks down), with horizontal and
    vertical apertures in radians.
    """

    t: float
    uav: str
    value: float  # radiation reading, arbitrary units
    detection: bool  # value above the sensor's threshold
    position: np.ndarray  # sensor position [E, N, U] m (estimate)
    yaw: float
    pitch: float
    max_range: float
    h_aperture: float
    v_aperture: float
    position_cov: np.ndarray  # 3×3

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> FireSensorReading:
        detection = _get(d, "detection")
        if not isinstance(detection, bool):
            raise MessageError("detection: expected a boolean")
        out = cls(
            t=finite_float(_get(d, "t"), "t"),
            uav=text(_get(d, "uav"), "uav"),
            value=finite_float(_get(d, "value"), "value"),
            detection=detection,
            position=vector(_get(d, "position"), 3, "position"),
            yaw=finite_float(_get(d, "yaw"), "yaw"),
            pitch=finite_float(_get(d, "pitch"), "pitch"),
            max_range=finite_float(_get(d, "max_range"), "max_range"),
            h_aperture=finite_float(_get(d, "h_aperture"), "h_aperture"),
            v_aperture=finite_float(_get(d, "v_aperture"), "v_aperture"),
            position_cov=covariance(_get(d, "position_cov"), 3, "position_cov"),
        )
        if out.max_range <= 0 or out.h_aperture <= 0 or out.v_aperture <= 0:
            raise MessageError("max_range and apertures must be positive")
        return out


@dataclass(frozen=True)
class CameraInfo:
    """Intrinsics and mounting of one camera (see :mod:`comets_core.frames` for the frames).

    ``K`` 3×3 pinhole matrix in pixels; ``dist`` OpenCV distortion ``(k1, k2, p1, p2, k3)``;
    ``mount`` the 3×3 rotation from the camera optical frame to the gimbal frame and
    ``mount_offset`` the camera's position in the body frame (m).
    """

    kind: str
    width: int
    height: int
    K: np.ndarray
    dist: np.ndarray
    mount: np.ndarray = field(default_factory=lambda: np.eye(3))
    mount_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> CameraInfo:
        width, height = _get(d, "width"), _get(d, "height")
        if not (isinstance(width, int) and isinstance(height, int) and width > 0 and height > 0):
            raise MessageError("width/height: expected positive integers")
        return cls(
            kind=text(_get(d, "kind"), "kind", CAMERA_KINDS),
            width=width,
            height=height,
            K=matrix(_get(d, "K"), (3, 3), "K"),
            dist=vector(_get(d, "dist"), 5, "dist"),
            mount=matrix(d.get("mount", np.eye(3)), (3, 3), "mount"),
            mount_offset=vector(d.get("mount_offset", np.zeros(3)), 3, "mount_offset"),
        )


@dataclass(frozen=True)
class Frame:
    """``uav/<uav>/cam/<cam>/frame`` (bulk: droppable, freshest wins): one JPEG image.

    ``pose`` is the vehicle's navigation estimate at the sensing time ``t``. Images inside the
    project are RGB (visual) or single-channel (IR) ``uint8``; OpenCV's BGR only at file I/O.
    ``truth_mask`` (optional, simulator only, PNG bytes) is the ground-truth fire mask.
    """

    t: float
    uav: str
    cam: str
    jpeg: bytes
    quality: int
    camera: CameraInfo
    pose: Pose
    truth_mask: bytes | None = None

    def to_dict(self, truth: bool = True) -> dict[str, Any]:
        """``truth=False``: without the simulator's truth (mask, true pose), which no AIIP reads:
        what an image channel sends over the air link."""
        d = {
            "t": self.t,
            "uav": self.uav,
            "cam": self.cam,
            "jpeg": self.jpeg,
            "quality": self.quality,
            "camera": self.camera.to_dict(),
            "pose": self.pose.to_dict(truth),
        }
        if truth and self.truth_mask is not None:
            d["truth_mask"] = self.truth_mask
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Frame:
        jpeg = _get(d, "jpeg")
        if not isinstance(jpeg, (bytes, bytearray)) or len(jpeg) < 4:
            raise MessageError("jpeg: expected JPEG bytes")
        quality = _get(d, "quality")
        if not isinstance(quality, int) or not 1 <= quality <= 100:
            raise MessageError("quality: expected an integer in 1..100")
        mask = d.get("truth_mask")
        if mask is not None and not isinstance(mask, (bytes, bytearray)):
            raise MessageError("truth_mask: expected PNG bytes")
        return cls(
            t=finite_float(_get(d, "t"), "t"),
            uav=text(_get(d, "uav"), "uav"),
            cam=text(_get(d, "cam"), "cam"),
            jpeg=bytes(jpeg),
            quality=quality,
            camera=CameraInfo.from_dict(_get(d, "camera")),
            pose=Pose.from_dict(_get(d, "pose")),
            truth_mask=None if mask is None else bytes(mask),
        )


@dataclass(frozen=True)
class FireMeasure:
    """One geolocated fire blob: ``[x_m, C_m]`` of paper §3.2 (eq. 1 through the UT)."""

    position: np.ndarray  # [E, N, U] m
    cov: np.ndarray  # 3×3 C_m
    pixel: np.ndarray  # blob centroid [u, v] px
    area_px: float

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> FireMeasure:
        return cls(
            position=vector(_get(d, "position"), 3, "position"),
            cov=covariance(_get(d, "cov"), 3, "cov"),
            pixel=vector(_get(d, "pixel"), 2, "pixel"),
            area_px=finite_float(_get(d, "area_px"), "area_px"),
        )


@dataclass(frozen=True)
class Measures:
    """``aiip/<uav>/<cam>/measures`` (control): the fire measures of one processed frame.

    ``pd``/``pf`` are the characterized detection / false-alarm probabilities (paper §3.1.3,
    Table I) of this sensor at the frame's JPEG quality. An empty ``measures`` list is a frame
    that saw no fire (negative information needs the matching ``View``).
    """

    t: float
    uav: str
    cam: str
    frame_seq: int
    pd: float
    pf: float
    measures: tuple[FireMeasure, ...]

    def to_dict(self) -> dict[str, Any]:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "measures"}
        d["measures"] = [m.to_dict() for m in self.measures]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Measures:
        items = _get(d, "measures")
        if not isinstance(items, (list, tuple)):
            raise MessageError("measures: expected a list")
        frame_seq = _get(d, "frame_seq")
        if not isinstance(frame_seq, int):
            raise MessageError("frame_seq: expected an integer")
        return cls(
            t=finite_float(_get(d, "t"), "t"),
            uav=text(_get(d, "uav"), "uav"),
            cam=text(_get(d, "cam"), "cam"),
            frame_seq=frame_seq,
            pd=probability(_get(d, "pd"), "pd"),
            pf=probability(_get(d, "pf"), "pf"),
            measures=tuple(FireMeasure.from_dict(m) for m in items),
        )


@dataclass(frozen=True)
class View:
    """``aiip/<uav>/<cam>/view`` (control): what one processed frame could see (for eq. 12).

    The camera's world pose as used by geolocation: ``position`` [E, N, U] and ``R_world_cam``
    (3×3, camera optical frame → world), with the intrinsics, so DACLE can test whether an alarm
    projects inside the image, lies in front of the camera and within ``max_range``; terrain
    occlusion is checked against the mission's DEM.
    """

    t: float
    uav: str
    cam: str
    frame_seq: int
    camera: CameraInfo
    position: np.ndarray
    R_world_cam: np.ndarray
    max_range: float
    pd: float
    pf: float

    def to_dict(self) -> dict[str, Any]:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d["camera"] = self.camera.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> View:
        frame_seq = _get(d, "frame_seq")
        if not isinstance(frame_seq, int):
            raise MessageError("frame_seq: expected an integer")
        return cls(
            t=finite_float(_get(d, "t"), "t"),
            uav=text(_get(d, "uav"), "uav"),
            cam=text(_get(d, "cam"), "cam"),
            frame_seq=frame_seq,
            camera=CameraInfo.from_dict(_get(d, "camera")),
            position=vector(_get(d, "position"), 3, "position"),
            R_world_cam=matrix(_get(d, "R_world_cam"), (3, 3), "R_world_cam"),
            max_range=finite_float(_get(d, "max_range"), "max_range"),
            pd=probability(_get(d, "pd"), "pd"),
            pf=probability(_get(d, "pf"), "pf"),
        )


@dataclass(frozen=True)
class Alarm:
    """``dacle/alarms/<id>`` (control): one tracked alarm ``[x_a, C_a, p]`` (paper §4.2)."""

    id: int
    t: float
    position: np.ndarray
    cov: np.ndarray
    p: float
    status: str
    sources: tuple[str, ...]  # e.g. "marvin/firesensor", "heliv/ir"
    n_measures: int
    merged_into: int | None = None  # status "merged": the alarm that absorbed this one

    def to_dict(self) -> dict[str, Any]:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d["sources"] = list(self.sources)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Alarm:
        alarm_id, n = _get(d, "id"), _get(d, "n_measures")
        if not isinstance(alarm_id, int) or not isinstance(n, int):
            raise MessageError("id/n_measures: expected integers")
        sources = _get(d, "sources")
        if not isinstance(sources, (list, tuple)) or not all(isinstance(s, str) for s in sources):
            raise MessageError("sources: expected a list of strings")
        merged_into = d.get("merged_into")
        if merged_into is not None and (
            isinstance(merged_into, bool) or not isinstance(merged_into, int)
        ):
            raise MessageError("merged_into: expected an integer alarm id or nil")
        status = text(_get(d, "status"), "status", ALARM_STATUSES)
        if (status == "merged") != (merged_into is not None):
            raise MessageError("merged_into: given exactly when status is 'merged'")
        return cls(
            id=alarm_id,
            t=finite_float(_get(d, "t"), "t"),
            position=vector(_get(d, "position"), 3, "position"),
            cov=covariance(_get(d, "cov"), 3, "cov"),
            p=probability(_get(d, "p"), "p"),
            status=status,
            sources=tuple(sources),
            n_measures=n,
            merged_into=merged_into,
        )


@dataclass(frozen=True)
class Event:
    """``dacle/events`` (control): a replanning event for the control centre."""

    t: float
    type: str
    alarm: int
    position: np.ndarray
    p: float

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Event:
        alarm = _get(d, "alarm")
        if not isinstance(alarm, int):
            raise MessageError("alarm: expected an integer id")
        return cls(
            t=finite_float(_get(d, "t"), "t"),
            type=text(_get(d, "type"), "type", EVENT_TYPES),
            alarm=alarm,
            position=vector(_get(d, "position"), 3, "position"),
            p=probability(_get(d, "p"), "p"),
        )


@dataclass(frozen=True)
class Task:
    """``uav/<uav>/task`` (control): what the control centre asks of one vehicle."""

    t: float
    uav: str
    kind: str
    waypoints: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (N, 3) ENU m
    target: np.ndarray | None = None  # point to look at, ENU m
    alarm: int | None = None

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Task:
        target = d.get("target") if isinstance(d, dict) else None
        alarm = d.get("alarm") if isinstance(d, dict) else None
        if alarm is not None and not isinstance(alarm, int):
            raise MessageError("alarm: expected an integer id or null")
        return cls(
            t=finite_float(_get(d, "t"), "t"),
            uav=text(_get(d, "uav"), "uav"),
            kind=text(_get(d, "kind"), "kind", TASK_KINDS),
            waypoints=matrix(d.get("waypoints", np.zeros((0, 3))), (-1, 3), "waypoints"),
            target=None if target is None else vector(target, 3, "target"),
            alarm=alarm,
        )


@dataclass(frozen=True)
class Grid:
    """``dacle/grid`` (telemetry, keep-latest): the fire-sensor probability grid (§4.1.2).

    ``probabilities[row, col]`` (float32, downsampled for monitoring): row 0 at the south edge;
    cell ``(i, j)`` covers east ``origin[0] + j * resolution`` to ``+ resolution`` and north
    ``origin[1] + i * resolution`` likewise (``origin`` is the south-west corner, metres).
    """

    t: float
    origin: np.ndarray  # [E, N] m
    resolution: float  # m per (downsampled) cell
    probabilities: np.ndarray  # (rows, cols)

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Grid:
        probs = matrix(_get(d, "probabilities"), (-1, -1), "probabilities")
        if probs.size == 0 or probs.min() < 0.0 or probs.max() > 1.0:
            raise MessageError("probabilities: expected a non-empty grid of values in [0, 1]")
        resolution = finite_float(_get(d, "resolution"), "resolution")
        if resolution <= 0:
            raise MessageError("resolution: must be positive")
        return cls(
            t=finite_float(_get(d, "t"), "t"),
            origin=vector(_get(d, "origin"), 2, "origin"),
            resolution=resolution,
            probabilities=probs.astype(np.float32),
        )


@dataclass(frozen=True)
class FrameAck:
    """``aiip/<uav>/<cam>/frame_ack`` (control): the AIIP received the frame sensed at ``t``.

    Written as a frame arrives, before it is processed, so the vehicle measures the image
    channel's goodput and delay on its own clock (:mod:`uav_sim.image_channel`, paper §2.2).
    ``bytes`` is the JPEG's length, ``frame_seq`` the frame record's sequence number.
    """

    t: float
    uav: str
    cam: str
    frame_seq: int
    bytes: int

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> FrameAck:
        seq, nbytes = _get(d, "frame_seq"), _get(d, "bytes")
        if not isinstance(seq, int) or seq < 0:
            raise MessageError("frame_seq: expected a non-negative integer")
        if not isinstance(nbytes, int) or nbytes < 0:
            raise MessageError("bytes: expected a non-negative integer")
        return cls(
            t=finite_float(_get(d, "t"), "t"),
            uav=text(_get(d, "uav"), "uav"),
            cam=text(_get(d, "cam"), "cam"),
            frame_seq=seq,
            bytes=nbytes,
        )


@dataclass(frozen=True)
class ChannelStatus:
    """``uav/<uav>/cam/<cam>/channel`` (control): the state of one camera's image channel.

    ``quality``, ``scale`` (resolution) and ``crop`` (side fraction of the centred region of
    interest) are those of the frame just sent. ``state`` is ``ok`` (the camera's own
    quality, resolution and rate), ``adapting`` (quality, resolution, region or rate lowered
    to fit the link) or ``cannot_carry`` (even the quality floor at the lowest resolution and
    rate does not fit: the control centre may lower the rate further or move the camera's
    AIIP on board). ``goodput`` bytes/s as measured, ``delay_p95`` s of
    publication-to-acknowledgement time over the recent frames.
    """

    t: float
    uav: str
    cam: str
    state: str
    quality: int
    scale: float
    crop: float
    period: float
    floor: int
    goodput: float
    delay_p95: float

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ChannelStatus:
        quality, floor = _get(d, "quality"), _get(d, "floor")
        for name, q in (("quality", quality), ("floor", floor)):
            if not isinstance(q, int) or not 1 <= q <= 100:
                raise MessageError(f"{name}: expected an integer in 1..100")
        out = cls(
            t=finite_float(_get(d, "t"), "t"),
            uav=text(_get(d, "uav"), "uav"),
            cam=text(_get(d, "cam"), "cam"),
            state=text(_get(d, "state"), "state", CHANNEL_STATES),
            quality=quality,
            scale=finite_float(_get(d, "scale"), "scale"),
            crop=finite_float(_get(d, "crop"), "crop"),
            period=finite_float(_get(d, "period"), "period"),
            floor=floor,
            goodput=finite_float(_get(d, "goodput"), "goodput"),
            delay_p95=finite_float(_get(d, "delay_p95"), "delay_p95"),
        )
        if not (0 < out.scale <= 1 and 0 < out.crop <= 1):
            raise MessageError("scale, crop: expected (0, 1]")
        if out.period <= 0 or out.goodput < 0 or out.delay_p95 < 0:
            raise MessageError("period must be positive, goodput and delay_p95 non-negative")
        return out


@dataclass(frozen=True)
class ChannelCommand:
    """``control/channel/<uav>/<cam>`` (control): the control centre's answer to a camera
    whose channel cannot carry the quality floor: frames may be as far apart as
    ``max_period`` s (the rate lowered below the channel's own minimum)."""

    t: float
    uav: str
    cam: str
    max_period: float

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ChannelCommand:
        out = cls(
            t=finite_float(_get(d, "t"), "t"),
            uav=text(_get(d, "uav"), "uav"),
            cam=text(_get(d, "cam"), "cam"),
            max_period=finite_float(_get(d, "max_period"), "max_period"),
        )
        if out.max_period <= 0:
            raise MessageError("max_period: must be positive")
        return out


# --------------------------------------------------------------------------- on the blackboard

#: the message type of each slot pattern of :mod:`comets_core.keys` (``from_dict`` checks it)
CHECKS: tuple[tuple[str, Any], ...] = (
    ("uav/*/pose", Pose),
    ("uav/*/firesensor", FireSensorReading),
    ("uav/*/cam/*/frame", Frame),
    ("uav/*/task", Task),
    ("aiip/*/*/measures", Measures),
    ("aiip/*/*/view", View),
    ("dacle/alarms/*", Alarm),
    ("dacle/events", Event),
    ("dacle/grid", Grid),
    ("aiip/*/*/frame_ack", FrameAck),
    ("uav/*/cam/*/channel", ChannelStatus),
    ("control/channel/*/*", ChannelCommand),
)

_REGISTERED: weakref.WeakKeyDictionary[Any, set[str]] = weakref.WeakKeyDictionary()


def register_checks(bb: Board, consumed: Iterable[str]) -> None:
    """Have ``bb`` refuse (and count as ``validator``) records on the slots a node consumes
    (``consumed``: keys or key expressions) that are not valid messages of the slot's type
    (:data:`CHECKS`, by ``from_dict``). Registering a key twice on one board is a no-op."""
    done = _REGISTERED.setdefault(bb, set())
    for keyexpr in consumed:
        if keyexpr in done:
            continue
        for pattern, message in CHECKS:
            if key_matches(pattern, keyexpr):
                bb.register_validator(keyexpr, message.from_dict)
                done.add(keyexpr)
                break
