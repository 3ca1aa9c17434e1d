"""A thermal camera with automatic gain control (AGC), as most drone thermal cameras stream.

The mission's infrared camera (:func:`uav_sim.appearance.render_ir`) is the paper's fixed-gain,
non-thermal micro-camera (§2): its grey levels estimate radiation intensity and fire saturates
the sensor. A thermal camera with AGC differs in the one way that matters to segmentation: it
maps each frame's own radiance range linearly to 8 bits, so no grey level means the same in two
frames (paper §3.1.2's thresholds must then be relative to each frame, :mod:`aiip.ir_relative`).

:func:`ir_radiance` gives the scene's radiance before any sensor clips it, in the fixed-gain
camera's units (a 300 K meadow near 90): terrain and sun-heated rocks/roofs as in
:func:`uav_sim.appearance.render_ir`, and flames at their physical radiance. Per pixel, flame
occupancy ``f`` mixes the ground's radiance with a 1000 K flame's, which in the 7-14 µm band
(Planck at 10 µm) is about 37 times a 300 K ground's: a fire far above a 340 K roof (about 2
times) once the camera no longer clips it. :func:`agc_frame` is the camera's gain: the frame's
range (its 1st percentile to its maximum) goes linearly to a random ``[lo, hi]``, ``lo`` in
0..160 and ``hi`` from ``lo + 60`` to 330, clipped to 0..255: dark and bright, compressed and
stretched frames over the whole 8-bit range, about a quarter of them saturating their top.
"""

from __future__ import annotations

import cv2
import numpy as np

from uav_sim.appearance import (
    _LUT_IR_BASE,
    _LUT_IR_SPAN,
    DISTRACTOR_HOT,
    SceneLayers,
    _check_layers,
    _unit_noise,
    hot_surface_radiance,
)

__all__ = ["FLAME_RADIANCE", "agc_frame", "ir_radiance", "render_agc_ir"]

_PLANCK_C2_UM_K = 14388.0  # second radiation constant, µm K
_BAND_UM = 10.0  # centre of the 7-14 µm band
_GROUND_K, _GROUND_LEVEL = 300.0, 90.0  # a meadow's temperature and its fixed-gain radiance
_FLAME_K = 1000.0


def _planck(temperature_k: float) -> float:
    # spectral radiance at _BAND_UM, up to a constant factor
    return 1.0 / np.expm1(_PLANCK_C2_UM_K / (_BAND_UM * temperature_k))


#: Radiance of a pixel filled by flame, in the fixed-gain camera's units (module notes).
FLAME_RADIANCE = float(_GROUND_LEVEL * _planck(_FLAME_K) / _planck(_GROUND_K))


def ir_radiance(
    layers: SceneLayers,
    rng: np.random.Generator,
    *,
    noise: float = 2.0,
    blur: float = 0.7,
    sun: float | None = None,
) -> np.ndarray:
    """Scene radiance (float32 HxW, fixed-gain camera units, never clipped) of one frame.

    Parameters
    ----------
    layers : SceneLayers
        Per-pixel maps of the frame.
    rng : numpy.random.Generator
        Source of the sun level, the flicker and the sensor noise.
    noise : float
        Standard deviation of the sensor noise (radiance units).
    blur : float
        Gaussian blur sigma of the optics, pixels (0 disables it).
    sun : float, optional
        Heating level of sun-exposed rocks/roofs, 0.5..1.15 as in
        :func:`uav_sim.appearance.render_ir`; drawn from ``rng`` when not given.

    Examples
    --------
    >>> import numpy as np
    >>> layers = SceneLayers.blank(24, 32)
    >>> layers.fire[10:14, 10:14] = 1.0
    >>> rad = ir_radiance(layers, np.random.default_rng(0), noise=0.0, blur=0.0)
    >>> bool(rad[12, 12] > 30 * rad[0, 0])  # a flame is tens of times the meadow
    True
    """
    layers = _check_layers(layers)
    span = cv2.LUT(layers.cover, _LUT_IR_SPAN).astype(np.float32)
    base = cv2.LUT(layers.cover, _LUT_IR_BASE).astype(np.float32)
    # sun heating: illumination 0.5..1.2 scales radiance by 0.925..1.1, as in render_ir
    rad = (span * layers.texture + base) * (0.25 * layers.shade + 0.8)
    dis = np.nonzero(layers.distractor & DISTRACTOR_HOT)
    if dis[0].size:
        level = rng.uniform(0.5, 1.15) if sun is None else float(sun)
        rad[dis] = hot_surface_radiance(layers.texture[dis], layers.shade[dis], level)
    fy, fx = np.nonzero(layers.fire)
    if fy.size:
        f = np.clip(layers.fire[fy, fx] * rng.uniform(0.85, 1.1), 0.0, 1.0)
        rad[fy, fx] = (1.0 - f) * rad[fy, fx] + f * FLAME_RADIANCE
    if blur > 0:
        rad = cv2.GaussianBlur(rad, (0, 0), blur)
    if noise > 0:
        rad = rad + np.float32(noise) * _unit_noise(rad.shape, rng)
    return rad.astype(np.float32)


def agc_frame(radiance: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """8-bit frame (uint8 HxW) of ``radiance`` through a random linear AGC (module notes).

    Examples
    --------
    >>> import numpy as np
    >>> rad = np.linspace(50.0, 500.0, 64 * 48, dtype=np.float32).reshape(48, 64)
    >>> frames = [agc_frame(rad, np.random.default_rng(s)) for s in range(50)]
    >>> tops, floors = [int(f.max()) for f in frames], [int(f.min()) for f in frames]
    >>> min(tops) < 150, max(floors) > 100, 255 in tops  # dark, bright, saturated frames
    (True, True, True)
    """
    r = np.asarray(radiance, np.float32)
    if r.ndim != 2 or r.size == 0 or not np.isfinite(r).all():
        raise ValueError(f"radiance: expected a finite non-empty HxW array, got {r.shape}")
    src_lo, src_hi = float(np.percentile(r, 1.0)), float(r.max())
    lo = rng.uniform(0.0, 160.0)
    hi = rng.uniform(lo + 60.0, 330.0)
    gain = (hi - lo) / max(src_hi - src_lo, 1e-6)
    return np.clip(np.round(lo + gain * (r - src_lo)), 0, 255).astype(np.uint8)


def render_agc_ir(layers: SceneLayers, rng: np.random.Generator) -> np.ndarray:
    """One frame of the AGC thermal camera: :func:`ir_radiance` then :func:`agc_frame`."""
    return agc_frame(ir_radiance(layers, rng), rng)
