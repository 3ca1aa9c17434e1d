"""Sequence stabilization to a common frame by homographies (paper §3.3, Video 4).

Each frame is registered to a **keyframe**, not to the previous frame: the keyframe's windows
are tracked directly into the current frame (:func:`aiip.matching.track_windows`, with the
last homography as LK's initial guess), filtered by the cluster constraint, and
``H_key←t`` is estimated by LMedS + Fair (:mod:`aiip.homography`). The frame's transform to the
reference (first frame) is ``H_ref←t = H_ref←key · H_key←t``.

Accumulating frame-to-frame homographies multiplies every frame's error into all later ones
(a random walk). With keyframes, the chain grows by one factor only when the keyframe is
**re-anchored**: when the tracked share of its windows falls below ``min_tracked`` or the overlap
of the current frame with it below ``min_overlap``, the current frame becomes the keyframe.
The drift of both strategies is measured on synthetic sequences with known motion
(tests/aiip/test_geo_stabilize.py, docs/geometry.md).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import NamedTuple

import cv2
import numpy as np

from aiip.homography import apply_h, find_homography
from aiip.matching import (
    MatchParams,
    cluster_neighbours,
    detect_corners,
    to_gray,
    track_windows,
)


@dataclass(frozen=True)
class StabilizeParams:
    """Keyframe policy and the matcher/estimator used per frame."""

    match: MatchParams = field(
        default_factory=lambda: MatchParams(max_corners=120, min_distance=12.0, lk_window=15)
    )
    method: str = "lmeds+fair"
    min_tracked: float = 0.5  # re-anchor when fewer of the keyframe's windows are inliers
    min_overlap: float = 0.7  # re-anchor when the frame overlaps the keyframe less
    anchor: str = "keyframe"  # "keyframe" or "previous" (frame-to-frame chain, for comparison)
    use_clusters: bool = True


class StepInfo(NamedTuple):
    """What one :meth:`Stabilizer.update` did."""

    H: np.ndarray  # frame t → reference pixels
    inliers: int
    tracked: int
    reanchored: bool
    ok: bool


def overlap_fraction(H: np.ndarray, width: int, height: int) -> float:
    """Share of the image area that ``H`` (image → image) keeps inside the image."""
    rect = np.array([[0, 0], [width, 0], [width, height], [0, height]], dtype=np.float32)
    quad = apply_h(H, rect.astype(np.float64)).astype(np.float32)
    if not np.all(np.isfinite(quad)):
        return 0.0
    if cv2.contourArea(quad) < 0:  # orientation for intersectConvexConvex
        quad = quad[::-1].copy()
    area, _ = cv2.intersectConvexConvex(rect, np.ascontiguousarray(quad))
    return float(area) / float(width * height)


class Stabilizer:
    """Incremental stabilizer: feed frames in order, get each frame's ``H`` to the reference."""

    def __init__(self, params: StabilizeParams | None = None) -> None:
        self.params = params or StabilizeParams()
        if self.params.anchor not in ("keyframe", "previous"):
            raise ValueError(f"anchor: {self.params.anchor!r} not 'keyframe' or 'previous'")
        self._key: np.ndarray | None = None
        self._key_pts = np.zeros((0, 2))
        self._H_ref_key = np.eye(3)
        self._H_key_t = np.eye(3)  # last estimate, LK's initial guess for the next frame
        self._shape: tuple[int, int] | None = None
        self.reanchors = 0

    def _anchor(self, gray: np.ndarray, H_ref_t: np.ndarray) -> None:
        self._key = gray
        self._key_pts = detect_corners(gray, self.params.match)
        self._key_nbr = cluster_neighbours(self._key_pts, self.params.match)
        self._H_ref_key = H_ref_t
        self._H_key_t = np.eye(3)

    def update(self, frame: np.ndarray) -> StepInfo:
        """Register one frame (RGB or grey ``uint8``); returns its transform to the reference."""
        gray = to_gray(frame)
        if self._key is None:
            self._shape = gray.shape
            self._anchor(gray, np.eye(3))
            return StepInfo(np.eye(3), len(self._key_pts), len(self._key_pts), True, True)
        if gray.shape != self._shape:
            raise ValueError(f"frame: shape {gray.shape} differs from the first {self._shape}")
        p = self.params
        pts = self._key_pts
        guess = apply_h(self._H_key_t, pts) if len(pts) else None
        dst, ok = track_windows(self._key, gray, pts, guess, p.match, self._key_nbr)
        if not p.use_clusters:  # plain LK (what the cluster constraint is compared with)
            ok = np.all(np.isfinite(dst), axis=1)
        res = find_homography(pts[ok], dst[ok], p.method)
        h, w = gray.shape
        good = res.H is not None
        if good:
            H_key_t = res.H
            n_in = int(res.inliers.sum())
            good = n_in >= 8 and overlap_fraction(np.linalg.inv(H_key_t), w, h) > 0.2
        if not good:
            # keep the last transform and start over from this frame
            H_ref_t = self._H_ref_key @ np.linalg.inv(self._H_key_t)
            self._anchor(gray, H_ref_t)
            self.reanchors += 1
            return StepInfo(H_ref_t, 0, int(ok.sum()), True, False)
        H_ref_t = self._H_ref_key @ np.linalg.inv(H_key_t)
        H_ref_t /= H_ref_t[2, 2]
        self._H_key_t = H_key_t
        reanchor = (
            p.anchor == "previous"
            or n_in < p.min_tracked * max(len(pts), 1)
            or overlap_fraction(np.linalg.inv(H_key_t), w, h) < p.min_overlap
        )
        if reanchor:
            self._anchor(gray, H_ref_t)
            self.reanchors += p.anchor != "previous"
        return StepInfo(H_ref_t, n_in, int(ok.sum()), reanchor, True)


def warp_to_reference(frame: np.ndarray, H_ref_t: np.ndarray) -> np.ndarray:
    """``frame`` warped into the reference frame's pixels (same size; uncovered pixels 0)."""
    h, w = frame.shape[:2]
    return cv2.warpPerspective(frame, H_ref_t, (w, h), flags=cv2.INTER_LINEAR)


def stabilize(
    frames: Iterable[np.ndarray], params: StabilizeParams | None = None
) -> Iterator[tuple[np.ndarray, StepInfo]]:
    """Yield ``(stabilized frame, StepInfo)`` for each frame of the sequence."""
    stab = Stabilizer(params)
    for frame in frames:
        info = stab.update(frame)
        yield warp_to_reference(frame, info.H), info


def psnr(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Peak signal-to-noise ratio (dB, 8-bit peak) of ``a`` vs ``b`` over ``mask``."""
    d = a.astype(np.float64) - b.astype(np.float64)
    if d.ndim == 3:
        d = d.reshape(d.shape[0], d.shape[1], -1)
        mse_map = (d * d).mean(axis=2)
    else:
        mse_map = d * d
    mse = float(mse_map[mask].mean()) if mask is not None else float(mse_map.mean())
    return float("inf") if mse == 0 else 10.0 * np.log10(255.0**2 / mse)


def interframe_psnr(frames: list[np.ndarray], Hs: list[np.ndarray] | None = None) -> float:
    """Mean PSNR of consecutive frames (the usual stabilization figure of merit).

    With ``Hs`` (each frame's transform to the reference, as used to warp it), only pixels
    covered in both warped frames count, so black borders neither help nor hurt.
    """
    if len(frames) < 2:
        raise ValueError("frames: need at least two frames")
    vals = []
    h, w = frames[0].shape[:2]
    masks = None
    if Hs is not None:
        ones = np.full((h, w), 255, np.uint8)
        masks = [cv2.warpPerspective(ones, H, (w, h), flags=cv2.INTER_NEAREST) == 255 for H in Hs]
    for i in range(1, len(frames)):
        m = None if masks is None else masks[i] & masks[i - 1]
        if m is not None and m.sum() < 0.05 * h * w:
            continue
        vals.append(psnr(frames[i], frames[i - 1], m))
    return float(np.mean(vals)) if vals else float("nan")
