"""Sequence stabilization to a common frame by homographies (paper §3.3, Video 4).

Every frame gets ``H_ref←t``, its homography to the reference (first) frame, and is warped
with it. Three ways of obtaining it are implemented and measured against each other
(docs/geometry.md):

* ``"previous"``: windows detected in frame t-1 are tracked into t, ``H_{t-1←t}`` is estimated
  by LMedS + Fair and the homographies are chained. Consecutive frames are consistent (high
  interframe PSNR) but every step's error stays in all later frames: the chain drifts.
* ``"keyframe"``: the keyframe's windows are tracked straight into each frame (with the last
  estimate as LK's initial guess) and ``H_ref←t = H_ref←key · H_key←t⁻¹``. The chain grows only
  when the keyframe is **re-anchored** (tracked share below ``min_tracked`` or overlap below
  ``min_overlap``), so drift nearly vanishes; but each frame's estimate is independent, and
  on non-planar scenes the interframe jitter of the registration is larger.
* ``"hybrid"`` (default): the ``"previous"`` chain, corrected every ``key_every`` frames by a
  keyframe registration measured as in ``"keyframe"``; the correction ``D = H_key H_chain⁻¹``
  is fed in gradually (a share ``pull`` per frame), so it bounds the drift without jolting the
  sequence. Keyframes are re-anchored on small overlap or tracked share.

The windows are corners (:func:`aiip.matching.detect_corners`) tracked by pyramidal LK and
validated by the cluster constraint (:func:`aiip.matching.track_windows`, §3.3.1).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import NamedTuple

import cv2
import numpy as np

from aiip.homography import HomographyResult, apply_h, find_homography
from aiip.matching import (
    MatchParams,
    cluster_neighbours,
    detect_corners,
    to_gray,
    track_windows,
)
from aiip.registration import Checks, assess

ANCHORS = ("hybrid", "keyframe", "previous")


@dataclass(frozen=True)
class StabilizeParams:
    """Keyframe policy and the matcher/estimator used per frame."""

    match: MatchParams = field(
        default_factory=lambda: MatchParams(
            max_corners=100, min_distance=12.0, lk_window=13, lk_levels=2, detect_levels=1
        )
    )
    method: str = "lmeds+fair"
    inlier_sigmas: float = 4.0  # LMedS inliers handed to Fair (clusters removed gross ones)
    lmeds_samples: int = 40  # after the cluster filter, outliers are few: 40 samples suffice
    anchor: str = "hybrid"
    min_tracked: float = 0.5  # re-anchor when fewer of the keyframe's windows are inliers
    min_overlap: float = 0.7  # re-anchor when the frame overlaps the keyframe less
    key_every: int = 10  # "hybrid": frames between keyframe measurements
    pull: float = 0.1  # "hybrid": share of the pending keyframe correction applied per frame
    use_clusters: bool = True
    #: the same minimums as ``comets match`` / mosaics (:class:`aiip.registration.Checks`); a
    #: frame whose estimate fails them is not registered (counted in ``Stabilizer.rejected``)
    checks: Checks = field(default_factory=Checks)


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


class _Windows(NamedTuple):
    gray: np.ndarray
    pts: np.ndarray
    nbr: np.ndarray


class Stabilizer:
    """Incremental stabilizer: feed frames in order, get each frame's ``H`` to the reference."""

    def __init__(self, params: StabilizeParams | None = None) -> None:
        self.params = params or StabilizeParams()
        if self.params.anchor not in ANCHORS:
            raise ValueError(f"anchor: {self.params.anchor!r} not one of {', '.join(ANCHORS)}")
        self._shape: tuple[int, int] | None = None
        self._key: _Windows | None = None
        self._prev: _Windows | None = None
        self._H_ref_key = np.eye(3)
        self._H_key_t = np.eye(3)  # keyframe → last frame (estimate; LK's initial guess)
        self._H_ref_prev = np.eye(3)
        self._pending = np.eye(3)  # keyframe correction not yet applied ("hybrid")
        self._age = 0
        self.reanchors = 0
        #: frames whose estimate failed the checks (kept at the last transform)
        self.rejected = 0
        self.last_reason = ""

    # ------------------------------------------------------------------ helpers
    def _windows(self, gray: np.ndarray) -> _Windows:
        pts = detect_corners(gray, self.params.match)
        return _Windows(gray, pts, cluster_neighbours(pts, self.params.match))

    def _track(self, w: _Windows, gray: np.ndarray, guess: np.ndarray | None):
        p = self.params
        dst, ok = track_windows(w.gray, gray, w.pts, guess, p.match, w.nbr)
        if not p.use_clusters:  # plain LK (what the cluster constraint is compared with)
            ok = np.all(np.isfinite(dst), axis=1)
        res = find_homography(
            w.pts[ok],
            dst[ok],
            p.method,
            inlier_sigmas=p.inlier_sigmas,
            lmeds_samples=p.lmeds_samples,
        )
        a = assess(
            res.H, w.pts[ok], dst[ok], res.inliers, res.sigma, self._shape, self._shape, p.checks
        )
        self.last_reason = a.reason
        return (res if a.ok else HomographyResult(None, res.inliers, res.sigma)), int(ok.sum())

    def _usable(self, res: HomographyResult) -> bool:
        if res.H is None:
            return False
        h, w = self._shape
        if overlap_fraction(np.linalg.inv(res.H), w, h) <= 0.2:
            self.last_reason = "overlap with the previous frame below 20 %"
            return False
        return True

    def _set_key(self, windows: _Windows, H_ref_t: np.ndarray) -> None:
        self._key = windows
        self._H_ref_key = H_ref_t
        self._H_key_t = np.eye(3)
        self._pending = np.eye(3)
        self._age = 0

    # ------------------------------------------------------------------ main step
    def update(self, frame: np.ndarray) -> StepInfo:
        """Register one frame (RGB or grey ``uint8``); returns its transform to the reference."""
        gray = to_gray(frame)
        if self._key is None:
            self._shape = gray.shape
            win = self._windows(gray)
            self._set_key(win, np.eye(3))
            self._prev = win
            return StepInfo(np.eye(3), len(win.pts), len(win.pts), True, True)
        if gray.shape != self._shape:
            raise ValueError(f"frame: shape {gray.shape} differs from the first {self._shape}")
        if self.params.anchor == "keyframe":
            return self._step_keyframe(gray)
        return self._step_chain(gray)

    def _fail(self, gray: np.ndarray, H_ref_t: np.ndarray, tracked: int) -> StepInfo:
        # keep the last transform and start over from this frame
        self.rejected += 1
        win = self._windows(gray)
        self._set_key(win, H_ref_t)
        self._prev, self._H_ref_prev = win, H_ref_t
        self.reanchors += 1
        return StepInfo(H_ref_t, 0, tracked, True, False)

    def _step_keyframe(self, gray: np.ndarray) -> StepInfo:
        p, key = self.params, self._key
        h, w = gray.shape
        res, tracked = self._track(key, gray, apply_h(self._H_key_t, key.pts))
        if not self._usable(res):
            return self._fail(gray, self._H_ref_key @ np.linalg.inv(self._H_key_t), tracked)
        H_ref_t = self._H_ref_key @ np.linalg.inv(res.H)
        H_ref_t /= H_ref_t[2, 2]
        self._H_key_t = res.H
        n_in = int(res.inliers.sum())
        reanchor = (
            n_in < p.min_tracked * max(len(key.pts), 1)
            or overlap_fraction(np.linalg.inv(res.H), w, h) < p.min_overlap
        )
        if reanchor:
            self._set_key(self._windows(gray), H_ref_t)
            self.reanchors += 1
        return StepInfo(H_ref_t, n_in, tracked, reanchor, True)

    def _step_chain(self, gray: np.ndarray) -> StepInfo:
        p = self.params
        h, w = gray.shape
        res, tracked = self._track(self._prev, gray, None)  # (t-1) → t
        if not self._usable(res):
            return self._fail(gray, self._H_ref_prev, tracked)
        H_chain = self._H_ref_prev @ np.linalg.inv(res.H)
        self._H_key_t = res.H @ self._H_key_t
        self._age += 1
        n_in = int(res.inliers.sum())
        reanchor = p.anchor == "previous"
        if p.anchor == "hybrid" and self._age % p.key_every == 0:
            key = self._key
            kres, _ = self._track(key, gray, apply_h(self._H_key_t, key.pts))
            if self._usable(kres):
                self._H_key_t = kres.H
                H_key = self._H_ref_key @ np.linalg.inv(kres.H)
                D = H_key @ np.linalg.inv(H_chain)
                self._pending = D / D[2, 2]
                reanchor = int(kres.inliers.sum()) < p.min_tracked * max(len(key.pts), 1)
            else:
                reanchor = True
        if p.anchor == "hybrid":
            step = np.eye(3) + p.pull * (self._pending - np.eye(3))
            H_ref_t = step @ H_chain
            self._pending = self._pending @ np.linalg.inv(step)
        else:
            H_ref_t = H_chain
        H_ref_t /= H_ref_t[2, 2]
        reanchor |= overlap_fraction(np.linalg.inv(self._H_key_t), w, h) < p.min_overlap
        win = self._windows(gray)  # the next step's windows (and the keyframe's, if anchored)
        if reanchor:
            pending = self._pending
            self._set_key(win, H_ref_t)
            self._pending = pending  # a correction under way continues on the new keyframe
            self.reanchors += p.anchor != "previous"
        self._prev, self._H_ref_prev = win, H_ref_t
        return StepInfo(H_ref_t, n_in, tracked, bool(reanchor), True)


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
