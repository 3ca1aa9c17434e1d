"""Automatic gain control (AGC) of 8-bit thermal cameras, for tests and benchmarks (paper §3.1.2).

Most drone thermal cameras stream 8-bit frames (JPEG/PNG) that their AGC has mapped from the
detector's raw signal: per frame, a gain and an offset chosen from what is in view, sometimes a
gamma, then a clip to 0..255. No grey level means the same temperature from one frame to the
next: a fire can sit at grey 120 in a frame the AGC compressed, a whole frame can be bright, and
in a frame without fire the AGC stretches the warmest benign object (a sun-heated roof) to 255.

* :func:`sensor_signal` restores what a simulated infrared frame lacks for that: the flame's own
  signal above the 8-bit clip (:data:`uav_sim.appearance.IR_FIRE_BASE` + span x occupancy), so
  the AGC sees fire far above the roofs, as the detector array of a thermal camera does.
* :func:`apply_agc` draws one frame's AGC and applies it (to that signal or to any 8-bit frame).

Pure functions: no I/O, randomness only from the given generator.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from uav_sim.appearance import IR_FIRE_BASE, IR_FIRE_SPAN, SceneLayers

__all__ = ["AgcRange", "apply_agc", "sensor_signal"]


@dataclass(frozen=True)
class AgcRange:
    """Ranges the per-frame AGC is drawn from (all grey levels of the 8-bit output).

    Attributes
    ----------
    lo : (min, max)
        Output level of the frame's 1st percentile (the AGC's offset): up to 215, a frame whose
        whole scene is bright.
    span : (min, max)
        Output span from ``lo`` to the level of the AGC's top input (the gain); ``lo + span``
        above 255 clips the top of the frame.
    stretch : float
        Share of frames whose top input goes exactly to 255 (min-max AGC): in a frame without
        fire, the warmest benign object becomes white.
    clip_share : (min, max)
        With probability ``clip_prob`` the top input is not the frame's maximum but the level
        that leaves this share of the pixels above it (histogram-clipping AGC), which saturates.
    clip_prob : float
        Probability of a histogram-clipping frame.
    gamma : (min, max) or None
        Gamma of the mapping (1 = linear); ``None``: linear.
    """

    lo: tuple[float, float] = (0.0, 215.0)
    span: tuple[float, float] = (40.0, 320.0)
    stretch: float = 0.3
    clip_share: tuple[float, float] = (0.001, 0.02)
    clip_prob: float = 0.0
    gamma: tuple[float, float] | None = (0.7, 1.4)


def sensor_signal(layers: SceneLayers, img: np.ndarray, *, blur: float = 0.7) -> np.ndarray:
    """The detector signal (float32 HxW) behind a simulated infrared frame of ``layers``.

    Equal to ``img`` except over the flames, where the 8-bit clip is undone: the flame signal
    :data:`~uav_sim.appearance.IR_FIRE_BASE` + :data:`~uav_sim.appearance.IR_FIRE_SPAN` x
    occupancy, blurred as the renderer blurs (``blur`` sigma in pixels), wherever it exceeds
    the frame. Sun-heated surfaces saturated in ``img`` stay at 255 (their signal tops out near
    265).

    Examples
    --------
    >>> import numpy as np
    >>> from uav_sim.appearance import SceneLayers, render_ir
    >>> layers = SceneLayers.blank(24, 32)
    >>> layers.fire[10:14, 10:14] = 1.0
    >>> img = render_ir(layers, np.random.default_rng(0))
    >>> s = sensor_signal(layers, img)
    >>> bool(s[12, 12] > 500 and s[0, 0] == img[0, 0])
    True
    """
    if not isinstance(layers, SceneLayers):
        raise ValueError(f"layers: expected SceneLayers, got {type(layers).__name__}")
    if not isinstance(img, np.ndarray) or img.shape != layers.shape or img.dtype != np.uint8:
        raise ValueError(f"img: expected a uint8 {layers.shape} infrared frame")
    out = img.astype(np.float32)
    if not layers.fire.any():
        return out
    flame = np.where(layers.fire > 0, IR_FIRE_BASE + IR_FIRE_SPAN * layers.fire, 0.0)
    flame = flame.astype(np.float32)
    if blur > 0:
        flame = cv2.GaussianBlur(flame, (0, 0), blur)
    return np.maximum(out, flame)


def apply_agc(
    frame: np.ndarray, rng: np.random.Generator, agc: AgcRange | None = None
) -> np.ndarray:
    """One frame as an 8-bit camera's AGC maps it: gain, offset, optional gamma, clip (uint8).

    The frame's 1st percentile goes to ``lo`` and its top input (the maximum, or with
    histogram clipping the level with a small share of pixels above it) to ``lo + span``, with
    ``lo``, ``span``, gamma and the clipping drawn from ``agc`` (see :class:`AgcRange`); levels
    above the top input continue on the same curve until 255.

    Parameters
    ----------
    frame : HxW array
        An infrared frame: the detector signal (:func:`sensor_signal`, float) or 8-bit grey.
    rng : numpy.random.Generator
        Source of this frame's gain, offset, gamma and clipping.
    agc : AgcRange, optional
        Ranges to draw from (defaults span the whole 8-bit range).

    Examples
    --------
    >>> import numpy as np
    >>> img = np.tile(np.arange(100, 164, dtype=np.uint8), (8, 1))
    >>> out = apply_agc(img, np.random.default_rng(1))
    >>> out.dtype == np.uint8 and out.shape == img.shape
    True
    >>> bool(np.all(np.diff(out[0].astype(int)) >= 0))  # the AGC keeps the order of levels
    True
    """
    a = agc or AgcRange()
    f = np.asarray(frame, np.float32)
    if f.ndim != 2 or f.size == 0 or not np.isfinite(f).all():
        raise ValueError(f"frame: expected a finite non-empty HxW array, got shape {f.shape}")
    src_lo = float(np.percentile(f, 1.0))
    if rng.random() < a.clip_prob:
        src_hi = float(np.quantile(f, 1.0 - rng.uniform(*a.clip_share)))
    else:
        src_hi = float(f.max())
    lo = rng.uniform(*a.lo)
    hi = 255.0 if rng.random() < a.stretch else lo + rng.uniform(*a.span)
    hi = max(hi, lo + 1.0)
    u = np.maximum(f - src_lo, 0.0) / max(src_hi - src_lo, 1e-3)
    if a.gamma is not None:
        u = u ** np.float32(rng.uniform(*a.gamma))
    out = lo + (hi - lo) * u
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)
