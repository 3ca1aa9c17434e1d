"""One camera's per-frame processing: JPEG → fire blobs → geolocated measures + view (§3).

:class:`FrameProcessor` is the pure part of an AIIP node (no I/O): it decodes the frame, runs the
trained detector (segmentation, binary correction, blobs, §3.1), geolocates each blob's base on
the DEM with the Unscented Transform (§3.2, eq. 1) and describes what the frame could see, so
that DACLE can apply negative information (eq. 12) when it saw no fire.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np

from aiip.blobs import extract_blobs
from aiip.detector import FireDetector
from aiip.geolocation import DEFAULT_MAX_RANGE, blob_base_pixel, geolocate_blobs
from aiip.pose_quality import PoseQuality, PoseQualityCheck
from comets_core import frames
from comets_core.dem import DEM
from comets_core.messages import FireMeasure, Frame, Measures, View

log = logging.getLogger(__name__)

#: The timing-error model the AIIP nodes use (aiip.pose_quality).
DEFAULT_POSE_QUALITY = PoseQuality()

#: Largest slant range (m) of the frames the shipped detectors were characterized on.
CHARACTERIZED_RANGE_M = 120.0


class FrameError(ValueError):
    """A frame could not be processed (corrupt JPEG, size not matching its camera)."""


_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}  # start-of-frame markers


def jpeg_size(data: bytes) -> tuple[int, int] | None:
    """``(width, height)`` from a JPEG's frame header, without decoding; None if the segments
    before it do not parse (then it is not a JPEG OpenCV should be handed)."""
    if data[:2] != b"\xff\xd8":
        return None
    i, n = 2, len(data)
    while i + 4 <= n:
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker in (0x01, *range(0xD0, 0xD8)):  # no length
            i += 2
            continue
        length = int.from_bytes(data[i + 2 : i + 4], "big")
        if marker in _SOF:
            if length < 8 or i + 9 > n:
                return None
            h = int.from_bytes(data[i + 5 : i + 7], "big")
            w = int.from_bytes(data[i + 7 : i + 9], "big")
            return w, h
        if marker in (0xD9, 0xDA) or length < 2:  # end of image, scan data: no frame header
            return None
        i += 2 + length
    return None


def decode_frame(frame: Frame) -> np.ndarray:
    """The frame's image: RGB ``uint8`` HxWx3 for visual cameras, ``uint8`` HxW for infrared.

    The header's size is checked against the camera before decoding, so a corrupt or hostile
    header claiming a huge image costs nothing (fuzzed in tests/fuzz)."""
    where = f"{frame.uav}/{frame.cam} t={frame.t}"
    size = jpeg_size(frame.jpeg)
    if size is None:
        raise FrameError(f"{where}: corrupt JPEG ({len(frame.jpeg)} bytes, no frame header)")
    if size != (frame.camera.width, frame.camera.height):
        raise FrameError(
            f"{where}: image is {size[0]}×{size[1]}, "
            f"camera says {frame.camera.width}×{frame.camera.height}"
        )
    buf = np.frombuffer(frame.jpeg, dtype=np.uint8)
    grey = frame.camera.kind == "ir"
    try:
        img = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE if grey else cv2.IMREAD_COLOR)
    except cv2.error:
        img = None
    if img is None:
        raise FrameError(f"{frame.uav}/{frame.cam} t={frame.t}: corrupt JPEG ({len(buf)} bytes)")
    if img.shape[:2] != (frame.camera.height, frame.camera.width):
        raise FrameError(
            f"{frame.uav}/{frame.cam} t={frame.t}: image is {img.shape[1]}×{img.shape[0]}, "
            f"camera says {frame.camera.width}×{frame.camera.height}"
        )
    return img if grey else cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


@dataclass(frozen=True)
class FrameResult:
    measures: Measures
    view: View
    image: np.ndarray  # decoded frame
    mask: np.ndarray  # corrected fire mask
    rejected: tuple[str, ...]  # why blobs gave no measure (grazing rays, off the map…)
    dropped: str = ""  # why the whole frame is not to be published (aiip.pose_quality)


class FrameProcessor:
    """Segment, geolocate and characterize the frames of one camera (AIIP, paper §3).

    Parameters
    ----------
    detector
        the trained detector of this camera's sensor, with its characterization table.
    dem
        the mission's map D (eq. 1).
    max_range
        metres; blobs farther along the ray are not geolocated.
    view_range
        metres; the range the detector's P_D / P_F hold at (they were characterized on
        frames of the mission's slant ranges, 20-120 m, ``uav_sim.imagesets``). The view
        claims no farther: a fire beyond it may be too few pixels to detect, so a frame that
        misses it is no negative information (eq. 12).
    max_blobs
        at most this many (largest) blobs per frame become measures.
    pose_quality
        timing-error model; each blob is geolocated with ``C_s`` inflated by the
        pose's rates, and frames taken while the line of sight turns too fast are dropped
        (:mod:`aiip.pose_quality`). None: ``C_s`` as sent, nothing dropped (the paper).
    """

    def __init__(
        self,
        detector: FireDetector,
        dem: DEM,
        *,
        max_range: float = DEFAULT_MAX_RANGE,
        view_range: float = CHARACTERIZED_RANGE_M,
        max_blobs: int = 8,
        pose_quality: PoseQuality | None = DEFAULT_POSE_QUALITY,
    ) -> None:
        self.detector = detector
        self.dem = dem
        self.max_range = float(max_range)
        self.view_range = float(view_range)
        self.max_blobs = int(max_blobs)
        self.pose_check = None if pose_quality is None else PoseQualityCheck(pose_quality)

    def process(self, frame: Frame, frame_seq: int) -> FrameResult:
        image = decode_frame(frame)
        pose, dropped = frame.pose, ""
        if self.pose_check is not None:
            checked, dropped = self.pose_check.check(frame.pose, frame.camera, frame.t)
            pose = frame.pose if checked is None else checked
        mask = self.detector.mask(image)
        pd, pf = self.detector.probabilities(frame.quality)
        measures: list[FireMeasure] = []
        rejected: list[str] = []
        blobs = extract_blobs(mask)[: self.max_blobs]
        if blobs and not dropped:
            bases = []
            for blob in blobs:  # loop over a frame's few blobs: the flame base of each (§3.2)
                u0, v0, w, h = blob.bbox
                vs, us = np.nonzero(mask[v0 : v0 + h, u0 : u0 + w])
                pixels = np.column_stack([us + u0, vs + v0]).astype(np.float64)
                bases.append(blob_base_pixel(pixels, pose, frame.camera))
            limit = [frame.camera.width - 1, frame.camera.height - 1]
            bases_arr = np.clip(np.array(bases), 0, limit)
            results = geolocate_blobs(
                bases_arr,
                np.array([b.covariance for b in blobs]),
                pose,
                frame.camera,
                self.dem,
                max_range=self.max_range,
            )
            for blob, base, geo in zip(blobs, bases_arr, results, strict=True):
                if geo.ok:
                    measures.append(FireMeasure(geo.position, geo.cov, base, float(blob.area)))
                else:
                    rejected.append(geo.reason)
        R_world_cam, C_world = frames.camera_pose(
            frame.pose.position, frame.pose.attitude, frame.pose.pan, frame.pose.tilt, frame.camera
        )
        common = dict(t=frame.t, uav=frame.uav, cam=frame.cam, frame_seq=frame_seq, pd=pd, pf=pf)
        view = View(
            camera=frame.camera,
            position=np.asarray(C_world, dtype=np.float64),
            R_world_cam=np.asarray(R_world_cam, dtype=np.float64),
            max_range=self.view_range,
            **common,
        )
        return FrameResult(
            Measures(measures=tuple(measures), **common),
            view,
            image,
            mask,
            tuple(rejected),
            dropped,
        )
