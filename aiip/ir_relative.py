"""Fire segmentation of 8-bit AGC thermal frames, relative to each frame (paper §3.1.2).

A thermal camera with automatic gain control maps each frame's own radiance range to 0..255,
so a grey level means nothing from one frame to the next: a fire may top out at 120 in one
frame, and the whole scene sit above 200 in the next. Every level here is in the frame's own
robust units,

    z = (grey - median) / scale,
    scale = max(IQR / 1.349, RANGE_SHARE * (maximum - median), 1 grey level),

from the histogram of the frame's valid pixels (the IQR of Gaussian noise is 1.349 sigma). A
linear gain and offset leave ``z`` unchanged, and so every decision below, as long as the
scale stays above one grey level. The middle term matters when a fire is in view: the AGC then
squeezes the terrain into two or three grey levels, whose IQR would make a roof two levels
warmer "ten robust units" up; a share of the frame's own range keeps the units honest (a flame at
the top of the frame is then 1 / RANGE_SHARE = 50 units up). A pixel is fire
above ``z_segment``; a region is confirmed with ``core_min`` pixels at or above ``z_core``. Both
levels are chosen on training frames (:func:`train_relative_rule`): ``z_segment`` has the best
pixel IoU with the masks, ``z_core`` the best object-level P_D with P_F at or under the target
(:func:`aiip.confirmation.choose_core_level`).

Why it works on a thermal camera: a flame is hundreds of kelvin above its surroundings, tens
of times their radiance in the 7-14 µm band, and a sun-heated roof a few tens of kelvin. When a
fire is in view the AGC squeezes the terrain into a few grey levels under it (``z`` in the
tens); without fire the roof is the top of the frame, a few robust units above the terrain.
It does not fit the paper's non-thermal camera, whose fixed gain saturates fire and roofs alike
at 255: there the grey level itself estimates radiation intensity (the model's "intensity"
response, :class:`aiip.ir_threshold.IRThresholdModel`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from aiip._checks import check_gray, check_mask
from aiip.binary import Correction, binary_correction, confirm_regions
from aiip.confirmation import choose_core_level

__all__ = ["MIN_SCALE", "RANGE_SHARE", "RelativeRule", "frame_z", "train_relative_rule"]

#: Lowest robust scale (grey levels): a frame whose terrain the AGC squeezed into one or two
#: levels still has a quantization step of 1.
MIN_SCALE = 1.0
#: Lowest robust scale as a share of the frame's median-to-maximum span (module notes).
RANGE_SHARE = 0.02

# candidate levels (robust units) the training chooses from
_SEGMENT_LEVELS = np.arange(1.0, 15.01, 0.5)
_CORE_LEVELS = np.arange(4.0, 80.01, 0.5)


def frame_z(img: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    """Each pixel's level in the frame's robust units (float32 HxW; module notes).

    Examples
    --------
    >>> import numpy as np
    >>> img = np.random.default_rng(0).integers(60, 120, (48, 64)).astype(np.uint8)
    >>> dim = (img // 2 + 100).astype(np.uint8)  # half the gain, a higher offset
    >>> bool(np.abs(frame_z(img) - frame_z(dim)).max() < 0.1)
    True
    """
    g = check_gray(img)
    m = None if valid is None else np.ascontiguousarray(check_mask(valid, g.shape, "valid"))
    hist = cv2.calcHist([g], [0], None if m is None else m.view(np.uint8), [256], [0, 256])
    cdf = np.cumsum(hist.ravel())
    if cdf[-1] == 0:  # nothing valid: no level is above anything
        return np.zeros(g.shape, np.float32)
    q1, med, q3 = (float(np.searchsorted(cdf, q * cdf[-1])) for q in (0.25, 0.5, 0.75))
    top = float(np.flatnonzero(hist.ravel())[-1])
    scale = max((q3 - q1) / 1.349, RANGE_SHARE * (top - med), MIN_SCALE)
    z = g.astype(np.float32)
    z -= np.float32(med)
    z *= np.float32(1.0 / scale)
    return z


@dataclass(frozen=True)
class RelativeRule:
    """Thresholds of 8-bit AGC frames in the frame's robust units (module notes).

    Attributes
    ----------
    z_segment : float
        A pixel above this many robust units over the frame's median is fire.
    z_core : float
        A fire region is confirmed with ``core_min`` (the model's) pixels above this level.
    """

    z_segment: float = 3.0
    z_core: float = 20.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.z_segment) and np.isfinite(self.z_core)):
            raise ValueError("z_segment and z_core must be finite")
        if not self.z_core >= self.z_segment:
            raise ValueError(f"z_core ({self.z_core}) must be >= z_segment ({self.z_segment})")

    def segment_core(
        self, img: np.ndarray, valid: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Fire mask and confirmation (core) mask of one 8-bit frame."""
        z = frame_z(img, valid)
        return z > self.z_segment, z >= self.z_core

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {"relative": np.array([self.z_segment, self.z_core])}

    @classmethod
    def from_arrays(cls, arrays: object) -> RelativeRule:
        if "relative" not in arrays:  # type: ignore[operator]
            return cls()
        z_segment, z_core = (float(v) for v in arrays["relative"])  # type: ignore[index]
        return cls(z_segment, z_core)


def train_relative_rule(
    images: Sequence[np.ndarray],
    masks: Sequence[np.ndarray],
    *,
    correction: Correction,
    min_area: int,
    core_min: int,
    pf_target: float,
) -> tuple[RelativeRule, dict]:
    """Levels of :class:`RelativeRule` chosen on ``images`` / ``masks`` (module notes), and the
    validation figures they were chosen with (``val_iou``, ``val_object_pd``, ``val_object_pf``).
    """
    zs = [frame_z(check_gray(img, f"images[{k}]")) for k, img in enumerate(images)]
    if len(masks) != len(zs):
        raise ValueError(f"images/masks: counts differ, {len(zs)} vs {len(masks)}")
    pairs = enumerate(zip(zs, masks, strict=True))
    truths = [check_mask(m, z.shape, f"masks[{k}]") for k, (z, m) in pairs]
    fire = [k for k, t in enumerate(truths) if t.any()]
    if not fire:
        raise ValueError("training set has no fire pixels: cannot learn a fire threshold")
    ious = np.zeros(_SEGMENT_LEVELS.size)
    for k in fire:
        z, t = zs[k], truths[k]
        # all levels at once: sorted levels of fire and background pixels against each candidate
        above_f = t.sum() - np.searchsorted(np.sort(z[t]), _SEGMENT_LEVELS, side="right")
        bg = np.sort(z[~t])
        above_b = bg.size - np.searchsorted(bg, _SEGMENT_LEVELS, side="right")
        ious += above_f / (t.sum() + above_b)
    best = int(np.argmax(ious))
    z_segment = float(_SEGMENT_LEVELS[best])
    finals = [
        confirm_regions(binary_correction(z > z_segment, correction), None, min_area=min_area)
        for z in zs
    ]
    levels = _CORE_LEVELS[_CORE_LEVELS >= z_segment]
    z_core, roc = choose_core_level(
        finals, zs, truths, core_min=core_min, pf_target=pf_target, candidates=levels
    )
    k = int(np.argmin(np.abs(roc["level"] - z_core)))
    info = {
        "val_iou": float(ious[best] / len(fire)),
        "val_object_pd": float(roc["pd"][k]),
        "val_object_pf": float(roc["pf"][k]),
    }
    return RelativeRule(z_segment, float(z_core)), info
