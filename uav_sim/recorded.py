"""Real input (docs/sim.md): recorded frames plus a pose log become the simulator's Frame messages.

A recorded flight (a video file or a folder of images, and a CSV pose log) is replayed as the
same :class:`~comets_core.messages.Frame` messages the simulator publishes, so AIIP processes it
exactly as a simulated one. Pose log columns (header row required, any order, extra columns
ignored; angles in degrees at this edge, SI/radians inside):

====================  ========  ============================================================
column                unit      meaning
====================  ========  ============================================================
``t``                 s         mission time of the pose (increasing)
``e``, ``n``, ``u``   m         position in the mission's local ENU frame
``roll_deg``          deg       IMU attitude, :mod:`comets_core.frames` convention (ZYX;
``pitch_deg``                   pitch > 0 nose up; yaw from east, counter-clockwise)
``yaw_deg``
``pan_deg``           deg       gimbal encoders (optional, default 0; tilt < 0 looks down)
``tilt_deg``
``frame``             —         optional: image file name (folder) or frame index (video)
                                sensed at this row's time
``std_e`` … ``std_u``             m    optional 1-σ of the position (default ``pos_std``)
``std_roll_deg`` …                deg  optional 1-σ of attitude and encoders
``std_tilt_deg``
====================  ========  ============================================================

Without a ``frame`` column, frame ``k`` is sensed at ``t0 + k / fps`` (the video's own frame
rate, or ``fps`` for a folder) and its pose is interpolated linearly in the log (angles
unwrapped). The pose covariance ``C_s`` is the diagonal of the standard deviations.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import cv2
import numpy as np

from comets_core.messages import CameraInfo, Frame, Pose
from uav_sim.render import encode_jpeg

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
_STD_COLS = (
    "std_e",
    "std_n",
    "std_u",
    "std_roll_deg",
    "std_pitch_deg",
    "std_yaw_deg",
    "std_pan_deg",
    "std_tilt_deg",
)


class RecordingError(ValueError):
    """The pose log or the frames cannot be read; the text says which file/row/column."""


@dataclass(frozen=True)
class PoseLog:
    """A pose log in SI units: times (N,), positions (N, 3), attitudes (N, 3) rad, pan/tilt (N,)
    rad, standard deviations (N, 8) over POSE_STATE, optional frame keys (N,)."""

    t: np.ndarray
    position: np.ndarray
    attitude: np.ndarray
    pan: np.ndarray
    tilt: np.ndarray
    std: np.ndarray
    frame: tuple[str, ...] | None = None

    @cached_property
    def _attitude_unwrapped(self) -> np.ndarray:  # once per log, not once per frame
        return np.unwrap(self.attitude, axis=0)

    @cached_property
    def _pan_unwrapped(self) -> np.ndarray:
        return np.unwrap(self.pan)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, float, float, np.ndarray]:
        """Pose interpolated at time ``t`` (clamped to the log's span)."""
        if not self.t[0] - 1e-9 <= t <= self.t[-1] + 1e-9:
            raise RecordingError(f"time {t:.3f} s outside the pose log [{self.t[0]}, {self.t[-1]}]")

        def lin(v: np.ndarray) -> np.ndarray:
            if v.ndim == 1:
                return np.interp(t, self.t, v)
            return np.array([np.interp(t, self.t, v[:, k]) for k in range(v.shape[1])])

        att = lin(self._attitude_unwrapped)
        att = (att + np.pi) % (2 * np.pi) - np.pi
        pan = float((lin(self._pan_unwrapped) + np.pi) % (2 * np.pi) - np.pi)
        return lin(self.position), att, pan, float(lin(self.tilt)), lin(self.std)


def read_pose_log(
    path: str | Path,
    *,
    pos_std: float = 0.5,
    att_std_deg: float = 1.0,
    enc_std_deg: float = 0.3,
) -> PoseLog:
    """Read a pose log CSV (module docstring for the columns)."""
    p = Path(path)
    try:
        with p.open(newline="") as fh:
            rows = list(csv.DictReader(fh))
    except OSError as exc:
        raise RecordingError(f"cannot read pose log {p}: {exc}") from None
    if not rows:
        raise RecordingError(f"{p}: no pose rows")
    cols = set(rows[0])
    need = ("t", "e", "n", "u", "roll_deg", "pitch_deg", "yaw_deg")
    missing = [c for c in need if c not in cols]
    if missing:
        raise RecordingError(f"{p}: missing column(s) {', '.join(missing)}")
    defaults = {"pan_deg": 0.0, "tilt_deg": 0.0}
    defaults.update({c: pos_std for c in _STD_COLS[:3]})
    defaults.update({c: att_std_deg for c in _STD_COLS[3:6]})
    defaults.update({c: enc_std_deg for c in _STD_COLS[6:]})

    def num(row: dict[str, str], col: str, i: int) -> float:
        raw = row.get(col)
        if raw is None or raw.strip() == "":
            if col in defaults:
                return float(defaults[col])
            raise RecordingError(f"{p}: row {i + 2}: empty {col!r}")
        try:
            v = float(raw)
        except ValueError:
            raise RecordingError(f"{p}: row {i + 2}: {col}={raw!r} is not a number") from None
        if not math.isfinite(v):
            raise RecordingError(f"{p}: row {i + 2}: {col} is not finite")
        return v

    names = ("t", "e", "n", "u", "roll_deg", "pitch_deg", "yaw_deg", "pan_deg", "tilt_deg")
    data = np.array([[num(r, c, i) for c in names + _STD_COLS] for i, r in enumerate(rows)])
    t = data[:, 0]
    if np.any(np.diff(t) <= 0):
        raise RecordingError(f"{p}: column t must be strictly increasing")
    std = data[:, 9:].copy()
    std[:, 3:] = np.radians(std[:, 3:])
    if np.any(std <= 0):
        raise RecordingError(f"{p}: standard deviations must be positive")
    frame = tuple(r["frame"].strip() for r in rows) if "frame" in cols else None
    return PoseLog(
        t=t,
        position=data[:, 1:4],
        attitude=np.radians(data[:, 4:7]),
        pan=np.radians(data[:, 7]),
        tilt=np.radians(data[:, 8]),
        std=std,
        frame=frame,
    )


class RecordedFrames:
    """Iterate a recorded flight as :class:`~comets_core.messages.Frame` messages.

    Parameters
    ----------
    source
        a video file (anything ``cv2.VideoCapture`` reads) or a folder of images (sorted
        by name).
    pose_log
        a :class:`PoseLog` or the path of its CSV.
    camera
        intrinsics of the camera that took the frames (its size must match the images).
    uav, cam
        names used in the messages (and hence in the keys).
    quality
        JPEG quality of the channel.
    fps, t0
        frame timing when the log has no ``frame`` column (``fps`` defaults to the
        video's rate; ``t0`` to the log's first time).
    """

    def __init__(
        self,
        source: str | Path,
        pose_log: PoseLog | str | Path,
        camera: CameraInfo,
        *,
        uav: str = "recorded",
        cam: str | None = None,
        quality: int = 75,
        fps: float | None = None,
        t0: float | None = None,
    ) -> None:
        self.source = Path(source)
        if not self.source.exists():
            raise RecordingError(f"no such video or image folder: {self.source}")
        self.log = pose_log if isinstance(pose_log, PoseLog) else read_pose_log(pose_log)
        self.camera = camera
        self.uav, self.cam = uav, cam or camera.kind
        if not 1 <= quality <= 100:
            raise RecordingError(f"quality: expected 1..100, got {quality}")
        self.quality = quality
        self.t0 = float(self.log.t[0] if t0 is None else t0)
        self.fps = fps
        self.is_video = self.source.is_file()

    def _images(self) -> Iterator[tuple[str, np.ndarray]]:
        """``(key, BGR-or-grey image)``: key is the file name or the frame index."""
        if self.is_video:
            cap = cv2.VideoCapture(str(self.source))
            if not cap.isOpened():
                raise RecordingError(f"cannot open video {self.source}")
            if self.fps is None:
                rate = cap.get(cv2.CAP_PROP_FPS)
                self.fps = rate if rate and math.isfinite(rate) and rate > 0 else 25.0
            k = 0
            try:
                while True:
                    ok, img = cap.read()
                    if not ok:
                        break
                    yield str(k), img
                    k += 1
            finally:
                cap.release()
        else:
            files = sorted(f for f in self.source.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES)
            if not files:
                raise RecordingError(f"{self.source}: no images ({', '.join(IMAGE_SUFFIXES)})")
            for f in files:
                img = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
                if img is None:
                    raise RecordingError(f"cannot decode image {f}")
                yield f.name, img

    def _time_of(self, index: int, key: str) -> float | None:
        log = self.log
        if log.frame is not None:
            try:
                return float(log.t[log.frame.index(key)])
            except ValueError:
                return None  # a frame the log does not list: skipped
        fps = self.fps or 25.0
        return self.t0 + index / fps

    def _to_project_image(self, img: np.ndarray) -> np.ndarray:
        if img.dtype != np.uint8:  # 16-bit thermal frames: scale to 8 bits
            img = cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
        if self.camera.kind == "ir":
            return img if img.ndim == 2 else cv2.cvtColor(img[..., :3], cv2.COLOR_BGR2GRAY)
        if img.ndim == 2:
            return cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
        return cv2.cvtColor(img[..., :3], cv2.COLOR_BGR2RGB)

    def __iter__(self) -> Iterator[Frame]:
        for index, (key, raw) in enumerate(self._images()):
            t = self._time_of(index, key)
            if t is None or not self.log.t[0] - 1e-9 <= t <= self.log.t[-1] + 1e-9:
                continue
            img = self._to_project_image(raw)
            if img.shape[:2] != (self.camera.height, self.camera.width):
                raise RecordingError(
                    f"frame {key}: {img.shape[1]}x{img.shape[0]} does not match the camera's "
                    f"{self.camera.width}x{self.camera.height}"
                )
            pos, att, pan, tilt, std = self.log.at(t)
            pose = Pose(
                t=t,
                uav=self.uav,
                position=pos,
                attitude=att,
                pan=pan,
                tilt=tilt,
                cov=np.diag(std**2),
            )
            yield Frame(
                t=t,
                uav=self.uav,
                cam=self.cam,
                jpeg=encode_jpeg(img, self.quality),
                quality=self.quality,
                camera=self.camera,
                pose=pose,
            )
