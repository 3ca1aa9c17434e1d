"""Infrared levels relative to each 8-bit frame's own statistics (paper §3.1.2, AGC cameras).

An 8-bit thermal camera's automatic gain control (AGC) maps every frame to 0..255 with its own
gain and offset, so a grey level is not a temperature and no fixed level (the simulator's
"3 pixels >= 242") can decide. Every level here is in the frame's own robust units, which a
gain and an offset leave unchanged (only the clip at 0 and 255 and the quantization do not):

* **Segmentation** (§3.1.2, after Martínez-de Dios & Ollero 2004): the ANFIS keeps the paper's
  scheme, histogram features in, threshold out, but reads normalized features and predicts the
  threshold in units of the whole frame, ``z(g) = (g - median) / max(1.4826 * MAD, 1)``
  (:func:`frame_stats`), as ``log(1 + z)``: ``z`` of the 99.5th percentile, ``z`` of the
  frame's top level, and the log share of pixels on the top plateau (within
  ``plateau_levels`` grey levels of the top).
* **Confirmation** (the region hysteresis of docs/segmentation.md) is measured against the
  frame's *background*: the valid pixels at or below the segmentation threshold and more than
  2 pixels from the segmented mask (:func:`background_stats`), so a fire filling a fifth of the
  frame, and its blurred edge, cannot inflate its own yardstick. Contrast is
  ``(g - m_b) / s_b`` with ``m_b`` the background's median and
  ``s_b = (q_b - m_b) / 2.326`` its upper-tail scale (``q_b`` its 99th percentile; 2.326 the
  standard normal's, so ``s_b`` is the standard deviation of a Gaussian background), at least
  one grey level. The upper tail, not the MAD, because a background of dark water and bright
  fields has a MAD of 40 levels and a fire standing 130 levels above its brightest field would
  read 3 units. The per-pixel evidence is that contrast plus ``plateau_bonus`` on the frame's
  top plateau (when that plateau holds at least ``plateau_min`` pixels, :func:`plateau_pixels`:
  a clipped fire, not a featureless frame's noise maximum); a region needs ``core_min``
  pixels with evidence >= ``core_z``. So a region is
  confirmed because it stands far above the background's upper tail (a fire the AGC did not
  clip), or because it sits on the frame's top and still stands ``core_z - plateau_bonus``
  units out (a fire the AGC or the sensor clipped). A fire-free frame whose AGC stretched a
  warm roof to 255 over a bright background has a small contrast and is not confirmed.
  ``core_z``, ``plateau_bonus``, ``plateau_levels`` and ``plateau_min`` are chosen on
  validation frames (:mod:`aiip.ir_levels`).
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np

from aiip._checks import check_gray, check_mask

__all__ = [
    "RELATIVE_FEATURE_NAMES",
    "FrameStats",
    "background_stats",
    "core_mask",
    "evidence_table",
    "frame_stats",
    "plateau_pixels",
    "relative_evidence",
    "relative_features",
    "z_to_level",
]

RELATIVE_FEATURE_NAMES = ("z_p995", "z_top", "plateau")
#: Largest ``z`` the features and thresholds represent (a fire on a flat, 1-level-MAD frame).
Z_CAP = 400.0
_LOG_CAP = float(np.log1p(Z_CAP))
_MAD_TO_SIGMA = 1.4826
#: Upper quantile of the background and the standard normal's quantile at it (the scale
#: ``(q - median) / 2.326`` is the standard deviation of a Gaussian background).
BG_QUANTILE = 0.99
_Z_BG_QUANTILE = 2.3263478740408408
#: Left out around the raw fire mask: 2 pixels, a blurred edge (sigma up to ~1 pixel).
_RING = np.ones((5, 5), np.uint8)
_LEVELS = np.arange(256, dtype=np.float64)


class FrameStats(NamedTuple):
    """Robust statistics of one 8-bit frame (grey levels): median, scale, top, valid pixels."""

    median: float
    scale: float
    top: float
    n: float


def _histogram(img: np.ndarray, valid: np.ndarray | None) -> np.ndarray:
    m = None if valid is None else np.ascontiguousarray(valid).view(np.uint8)
    return cv2.calcHist([img], [0], m, [256], [0, 256]).ravel().astype(np.float64)


def frame_stats(img: np.ndarray, valid: np.ndarray | None = None) -> FrameStats:
    """Median, robust scale (1.4826 MAD, at least 1 level) and top level of a uint8 frame.

    ``valid`` (bool HxW) restricts them to those pixels. A frame without valid pixels gives
    ``FrameStats(0, 1, 0, 0)``.

    Examples
    --------
    >>> img = np.full((10, 10), 100, np.uint8); img[0, :5] = 250
    >>> frame_stats(img)
    FrameStats(median=100.0, scale=1.0, top=250.0, n=100.0)
    """
    img = check_gray(img)
    if valid is not None:
        valid = check_mask(valid, img.shape, "valid")
    h = _histogram(img, valid)
    n = float(h.sum())
    if n == 0:
        return FrameStats(0.0, 1.0, 0.0, 0.0)
    med = float(np.searchsorted(np.cumsum(h), 0.5 * n))
    dev = np.bincount(np.abs(_LEVELS - med).astype(np.intp), weights=h, minlength=256)
    mad = float(np.searchsorted(np.cumsum(dev), 0.5 * n))
    top = float(np.flatnonzero(h)[-1])
    return FrameStats(med, max(_MAD_TO_SIGMA * mad, 1.0), top, n)


def background_stats(
    img: np.ndarray,
    threshold: float,
    valid: np.ndarray | None = None,
    *,
    top: float | None = None,
    segmented: np.ndarray | None = None,
) -> FrameStats:
    """Median and upper-tail scale of a frame's background: its valid pixels ``<= threshold``
    farther than 2 pixels (chessboard) from ``segmented`` (bool HxW, the raw fire mask).

    ``scale = (q - median) / 2.326`` with ``q`` the background's 99th percentile (module
    notes), at least 1 grey level; ``top`` is carried over (default: the whole frame's top
    level), since the confirmation's plateau is the frame's top, not the background's. The
    ring around ``segmented`` is left out because a large fire's blurred edge, just under the
    threshold, would otherwise be the background's upper tail. A frame without background
    pixels gives ``FrameStats(0, 1, top, 0)``.

    Examples
    --------
    A fire covering a quarter of the frame does not change its background's statistics:

    >>> rng = np.random.default_rng(0)
    >>> img = rng.normal(80, 4, (40, 40)).clip(0, 255).astype(np.uint8)
    >>> bg = background_stats(img, 200)
    >>> img[:20, :20] = 255
    >>> fire = background_stats(img, 200, segmented=img > 200)
    >>> abs(fire.median - bg.median) <= 2, round(bg.scale), fire.top
    (True, 4, 255.0)
    >>> (255 - fire.median) / fire.scale > 30  # the fire stands far out of it
    True
    """
    img = check_gray(img)
    if valid is not None:
        valid = check_mask(valid, img.shape, "valid")
    if top is None:
        nz = np.flatnonzero(_histogram(img, valid))
        top = float(nz[-1]) if nz.size else 0.0
    if segmented is not None:
        seg = np.ascontiguousarray(check_mask(segmented, img.shape, "segmented")).view(np.uint8)
        outside = cv2.dilate(seg, _RING) == 0
        valid = outside if valid is None else valid & outside
    h = _histogram(img, valid)
    h[int(np.clip(np.floor(threshold), -1, 255)) + 1 :] = 0.0
    n = float(h.sum())
    if n == 0:
        return FrameStats(0.0, 1.0, float(top), 0.0)
    cdf = np.cumsum(h)
    med = float(np.searchsorted(cdf, 0.5 * n))
    q = float(np.searchsorted(cdf, BG_QUANTILE * n))
    return FrameStats(med, max((q - med) / _Z_BG_QUANTILE, 1.0), float(top), n)


def _squash(z: float) -> float:
    return float(np.clip(np.log1p(max(z, 0.0)) / _LOG_CAP, 0.0, 1.0))


def relative_features(
    img: np.ndarray,
    valid: np.ndarray | None = None,
    *,
    plateau_levels: float = 2.0,
    stats: FrameStats | None = None,
) -> np.ndarray:
    """Gain- and offset-invariant histogram features (3,) in [0, 1] (module notes).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> img = rng.normal(90, 8, (60, 80)).clip(0, 255).astype(np.uint8)
    >>> img[20:25, 30:36] = 200
    >>> agc = np.clip(1.4 * img.astype(float) - 40, 0, 255).astype(np.uint8)
    >>> bool(np.allclose(relative_features(img), relative_features(agc), atol=0.05))
    True
    """
    img = check_gray(img)
    if valid is not None:
        valid = check_mask(valid, img.shape, "valid")
    s = stats or frame_stats(img, valid)
    if s.n == 0:
        return np.array([0.0, 0.0, 0.0])
    h = _histogram(img, valid)
    p995 = float(np.searchsorted(np.cumsum(h), 0.995 * s.n))
    lo = int(max(0.0, s.top - plateau_levels))
    share = h[lo:].sum() / s.n
    plateau = (np.clip(np.log10(share + 1e-5), -5.0, 0.0) + 5.0) / 5.0
    return np.array(
        [_squash((p995 - s.median) / s.scale), _squash((s.top - s.median) / s.scale), plateau]
    )


def z_to_level(z: float, stats: FrameStats) -> float:
    """Grey level at ``z`` robust units above the frame's median (not clipped)."""
    return stats.median + z * stats.scale


def evidence_table(stats: FrameStats, *, plateau_levels: float, plateau_bonus: float) -> np.ndarray:
    """Confirmation evidence of each grey level 0..255 (float64 (256,)): contrast against
    ``stats`` (:func:`background_stats`), plus ``plateau_bonus`` on the top plateau (within
    ``plateau_levels`` grey levels of ``stats.top``). Non-decreasing in the grey level.

    Examples
    --------
    >>> t = evidence_table(FrameStats(100, 10, 250, 1), plateau_levels=0, plateau_bonus=5)
    >>> float(t[120]), float(t[250])
    (2.0, 20.0)
    """
    table = (_LEVELS - stats.median) / stats.scale
    table[_LEVELS >= stats.top - plateau_levels] += plateau_bonus
    return table


def relative_evidence(
    img: np.ndarray, stats: FrameStats, *, plateau_levels: float, plateau_bonus: float
) -> np.ndarray:
    """Per-pixel confirmation evidence (float32 HxW), :func:`evidence_table` of each pixel."""
    table = evidence_table(stats, plateau_levels=plateau_levels, plateau_bonus=plateau_bonus)
    table = table.astype(np.float32)
    return table[check_gray(img)]


def plateau_pixels(
    img: np.ndarray, top: float, plateau_levels: float, valid: np.ndarray | None = None
) -> int:
    """Valid pixels of the frame's top plateau (within ``plateau_levels`` grey levels of
    ``top``), the count that decides whether the plateau bonus applies.

    Examples
    --------
    >>> img = np.zeros((6, 6), np.uint8); img[0, :4] = 255; img[1, 0] = 254
    >>> plateau_pixels(img, 255, 0), plateau_pixels(img, 255, 1)
    (4, 5)
    """
    img = check_gray(img)
    _, above = cv2.threshold(img, top - plateau_levels - 1, 1, cv2.THRESH_BINARY)
    if valid is not None:
        above &= np.ascontiguousarray(check_mask(valid, img.shape, "valid")).view(np.uint8)
    return int(cv2.countNonZero(above))


def core_mask(
    img: np.ndarray,
    stats: FrameStats,
    *,
    core_z: float,
    plateau_levels: float,
    plateau_bonus: float,
) -> np.ndarray:
    """Pixels whose :func:`relative_evidence` reaches ``core_z`` (bool HxW), one LUT pass.

    Examples
    --------
    >>> img = np.full((8, 8), 60, np.uint8); img[2:4, 2:4] = 90
    >>> s = background_stats(img, 70)
    >>> int(core_mask(img, s, core_z=20, plateau_levels=0, plateau_bonus=0).sum())
    4
    """
    table = evidence_table(stats, plateau_levels=plateau_levels, plateau_bonus=plateau_bonus)
    table = table >= core_z
    return cv2.LUT(check_gray(img), table.astype(np.uint8)).view(bool)
