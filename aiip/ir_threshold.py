"""Infrared fire segmentation by training-based threshold selection (paper §3.1.2).

After Martínez-de Dios & Ollero (2004): features of the image's grey-level histogram taken at
several resolutions feed an ANFIS (:mod:`aiip.anfis`) trained to output the threshold an expert
would choose. Here the "expert" threshold of a training image is the one that best separates its
ground-truth mask (largest IoU of ``img > t`` against the mask, computed for all 256 thresholds at
once from cumulative histograms).

Features (few and informative, so the grid partition's ``m ** n`` rules stay trainable; see
docs/segmentation.md), all in [0, 1]:

1. ``mode``: position of the main mode of the coarse histogram (Gaussian-smoothed, sigma 8
   levels): the background radiance level, which follows sun and automatic gain.
2. ``tail``: the 99.5th percentile (fine resolution): how bright the brightest structures are.
3. ``saturated``: log10 of the share of pixels at 250 or more, mapped from [-5, 0] to [0, 1]: the
   mass of the saturated tail where fire (and strongly heated roofs) lie on a non-thermal camera.

A frame without fire has no best threshold (any ``t >= max(img)`` is perfect); its training
target is ``max(max(img), median fire threshold)``, i.e. "do not go below what fire frames need,
and stay above everything in this frame".

Two modes for 8-bit frames (``IRThresholdModel.mode``): ``"absolute"`` (the features above, the
threshold in grey levels, confirmation by ``core_min`` pixels >= ``core_level``: right for a
camera with a fixed gain only) and ``"relative"`` (:mod:`aiip.ir_relative`: the same ANFIS
scheme on features and thresholds in the frame's own robust units, confirmation by the
contrast against the frame's background and its top plateau, levels chosen per group of
validation frames by :mod:`aiip.ir_levels`), which is what 8-bit AGC thermal cameras need and
what ``train_ir_threshold`` makes by default.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import cv2
import numpy as np
from scipy.ndimage import gaussian_filter1d

from aiip import _model_io
from aiip._checks import check_gray, check_mask
from aiip.anfis import ANFIS
from aiip.binary import Correction, binary_correction, confirm_regions
from aiip.characterization_table import CharacterizationTable
from aiip.confirmation import choose_core_level
from aiip.ir_levels import confirm_relative
from aiip.ir_relative import (
    RELATIVE_FEATURE_NAMES,
    Z_CAP,
    FrameStats,
    background_stats,
    core_mask,
    frame_stats,
    plateau_pixels,
    relative_evidence,
    relative_features,
    z_to_level,
)
from aiip.radiometric import RadiometricRule

__all__ = [
    "FEATURE_NAMES",
    "IRThresholdModel",
    "best_threshold",
    "histogram_features",
    "iou",
    "otsu_threshold",
    "train_ir_threshold",
]

KIND = "ir_anfis"
FEATURE_NAMES = ("mode", "tail", "saturated")
MODES = ("absolute", "relative")
#: Relative mode: the threshold stays this many grey levels under the frame's top, so the top
#: plateau (JPEG ringing included) is always segmented and left to the confirmation.
TOP_KEEP = 2.0


def _histogram(img: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    m = None if valid is None else np.ascontiguousarray(valid).view(np.uint8)
    return cv2.calcHist([img], [0], m, [256], [0, 256]).ravel().astype(np.float64)


def histogram_features(img: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    """Multiresolution histogram features (3,) of an infrared uint8 image (see module notes).

    ``valid`` (bool HxW) restricts the histogram to those pixels, e.g. to leave out burned-in
    on-screen graphics that would otherwise pose as a saturated tail.
    """
    img = check_gray(img)
    if valid is not None:
        valid = check_mask(valid, img.shape, "valid")
    h = _histogram(img, valid)
    n = h.sum()
    if n == 0:  # nothing valid: a neutral, fire-free histogram
        return np.array([0.5, 0.5, 0.0])
    coarse = gaussian_filter1d(h, 8.0, mode="nearest")
    mode = float(np.argmax(coarse)) / 255.0
    cdf = np.cumsum(h) / n
    tail = float(np.searchsorted(cdf, 0.995)) / 255.0
    sat = h[250:].sum() / n
    saturated = (np.clip(np.log10(sat + 1e-5), -5.0, 0.0) + 5.0) / 5.0
    return np.array([mode, tail, saturated])


def iou(pred: np.ndarray, truth: np.ndarray) -> float:
    """Intersection over union of two masks (1.0 when both are empty)."""
    p, t = check_mask(pred, name="pred"), check_mask(truth, name="truth")
    if p.shape != t.shape:
        raise ValueError(f"pred/truth: shapes differ, {p.shape} vs {t.shape}")
    union = np.count_nonzero(p | t)
    return 1.0 if union == 0 else np.count_nonzero(p & t) / union


def best_threshold(img: np.ndarray, mask: np.ndarray) -> tuple[int, float]:
    """Threshold ``t`` (fire is ``img > t``) with the largest IoU against ``mask``, and that IoU.

    All 256 thresholds are scored at once from the cumulative histograms of fire and background.
    Without fire pixels it returns ``(max(img), 1.0)`` (nothing detected).
    """
    img = check_gray(img)
    m = check_mask(mask, img.shape)
    hf = np.bincount(img[m], minlength=256).astype(np.float64)
    hb = np.bincount(img[~m], minlength=256).astype(np.float64)
    if hf.sum() == 0:
        return int(img.max()), 1.0
    # pixels strictly above t: reverse cumulative sums shifted by one
    above_f = np.concatenate([np.cumsum(hf[::-1])[::-1][1:], [0.0]])
    above_b = np.concatenate([np.cumsum(hb[::-1])[::-1][1:], [0.0]])
    scores = above_f / (hf.sum() + above_b)
    t = int(np.argmax(scores))
    return t, float(scores[t])


def otsu_threshold(img: np.ndarray) -> int:
    """Otsu's threshold (fire is ``img > t``), the classical baseline for §3.1.2."""
    t, _ = cv2.threshold(check_gray(img), 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    return int(t)


@dataclass
class IRThresholdModel:
    """ANFIS threshold selector for infrared frames (paper §3.1.2) and its detection settings.

    Attributes
    ----------
    anfis : ANFIS
        Maps :func:`histogram_features` to a threshold in grey levels.
    t_min : float
        Lowest threshold the model may output (the lowest expert threshold seen in training,
        a guard against extrapolation on unusual histograms).
    core_level, core_min : float, int
        Region confirmation: a region is a fire alarm only with ``core_min`` pixels at or above
        ``core_level`` (fire saturates the non-thermal sensor; warm roofs mostly do not).
        Absolute mode only; ``core_min`` is used by both modes and the radiometric rule.
    mode : str
        ``"absolute"`` or ``"relative"`` (module notes). In relative mode ``t_min`` and the
        ANFIS output are in the frame's robust units (``log(1 + z)`` for the ANFIS).
    core_z, plateau_levels, plateau_bonus : float
        Relative confirmation (:func:`aiip.ir_relative.core_mask`).
    plateau_min : int
        The bonus applies only when the frame's top plateau holds at least this many pixels
        (:func:`aiip.ir_relative.plateau_pixels`): a clipped fire, not the few pixels at a
        featureless frame's noise maximum.
    radiometric : RadiometricRule
        Physical thresholds used instead for radiometric (uint16 / float) frames.
    correction, min_area, characterization, meta : as in :class:`aiip.visual_lut.VisualLUT`.
    """

    anfis: ANFIS
    t_min: float = 0.0
    core_level: float = 255.0
    core_min: int = 0
    mode: str = "absolute"
    core_z: float = Z_CAP
    plateau_levels: float = 2.0
    plateau_bonus: float = 0.0
    plateau_min: int = 0
    radiometric: RadiometricRule = field(default_factory=RadiometricRule)
    correction: Correction = field(default_factory=Correction)
    min_area: int = 4
    characterization: CharacterizationTable | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode: expected one of {MODES}, got {self.mode!r}")

    @property
    def sensor(self) -> str:
        return "ir"

    def features(self, img: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
        """The ANFIS inputs of one frame in this model's mode."""
        if self.mode == "relative":
            return relative_features(img, valid)
        return histogram_features(img, valid)

    def threshold(self, img: np.ndarray, valid: np.ndarray | None = None) -> float:
        """Threshold predicted for one frame (fire is ``img > t``), from its ``valid`` pixels."""
        if self.mode == "relative":
            return self._relative_threshold(img, valid, frame_stats(img, valid))
        t = float(self.anfis.predict(histogram_features(img, valid)[None])[0])
        return float(np.clip(t, self.t_min, 255.0))

    def _relative_threshold(self, img: np.ndarray, valid: np.ndarray | None, stats) -> float:
        x = relative_features(img, valid, stats=stats)
        y = float(self.anfis.predict(x[None])[0])
        z = max(float(np.expm1(np.clip(y, 0.0, np.log1p(Z_CAP)))), self.t_min)
        # never above the frame's top plateau: whatever is hottest is segmented and the
        # confirmation decides (a bright AGC frame's predicted level can pass its maximum)
        t = min(z_to_level(z, stats), stats.top - 1.0 - TOP_KEEP)
        return float(np.clip(t, 0.0, 255.0))

    def segment(self, img: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
        """Raw fire mask (bool HxW) of an infrared uint8 frame (§3.1.2)."""
        t = self.threshold(img, valid)
        _, out = cv2.threshold(img, int(np.floor(t)), 1, cv2.THRESH_BINARY)
        return out.view(bool)

    def segment_core(
        self, img: np.ndarray, valid: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Raw fire mask and the confirmation (core) mask of one frame (threshold from the
        ``valid`` pixels' histogram; the masks themselves are not restricted here).

        8-bit frames take the ANFIS threshold; uint16 / float frames are radiometric and take
        the physical rule of :attr:`radiometric`.
        """
        if isinstance(img, np.ndarray) and img.ndim == 2 and img.dtype != np.uint8:
            return self.radiometric.segment_core(img)
        if self.mode == "relative":
            stats = frame_stats(img, valid)
            t = self._relative_threshold(img, valid, stats)
            _, out = cv2.threshold(img, int(np.floor(t)), 1, cv2.THRESH_BINARY)
            raw = out.view(bool)
            if self.core_min <= 0:
                return raw, None
            core = core_mask(
                img,
                background_stats(img, t, valid, top=stats.top, segmented=raw),
                core_z=self.core_z,
                plateau_levels=self.plateau_levels,
                plateau_bonus=self._bonus(img, stats.top, valid),
            )
            return raw, core
        raw = self.segment(img, valid)
        if self.core_min <= 0:
            return raw, None
        _, core = cv2.threshold(img, float(np.ceil(self.core_level)) - 1, 1, cv2.THRESH_BINARY)
        return raw, core.view(bool)

    def _bonus(self, img: np.ndarray, top: float, valid: np.ndarray | None) -> float:
        if self.plateau_min > 0:
            if plateau_pixels(img, top, self.plateau_levels, valid) < self.plateau_min:
                return 0.0
        return self.plateau_bonus

    def background(self, img: np.ndarray, valid: np.ndarray | None = None) -> FrameStats:
        """Relative mode: the frame's background statistics (:func:`background_stats` of the
        pixels at or below its predicted threshold and not next to a segmented pixel)."""
        stats = frame_stats(img, valid)
        t = self._relative_threshold(img, valid, stats)
        return background_stats(img, t, valid, top=stats.top, segmented=img > int(np.floor(t)))

    def evidence(self, img: np.ndarray) -> np.ndarray:
        """Per-pixel evidence compared with ``core_level`` (absolute: the grey level) or with
        ``core_z`` (relative: :func:`aiip.ir_relative.relative_evidence` against the frame's
        :meth:`background`)."""
        if self.mode == "relative":
            bg = self.background(img)
            return relative_evidence(
                img,
                bg,
                plateau_levels=self.plateau_levels,
                plateau_bonus=self._bonus(img, bg.top, None),
            )
        return check_gray(img)

    def save(self, path: str | os.PathLike) -> None:
        """Write the model as ``.npz``."""
        arrays = _model_io.common_arrays(
            KIND, self.correction, self.min_area, self.characterization, self.meta
        )
        arrays.update(self.anfis.to_arrays())
        arrays["t_min"] = np.array(self.t_min)
        arrays["core_level"] = np.array(self.core_level)
        arrays["core_min"] = np.array(self.core_min)
        arrays["mode"] = np.array(self.mode)
        arrays["relative"] = np.array(
            [self.core_z, self.plateau_levels, self.plateau_bonus, self.plateau_min]
        )
        arrays.update(self.radiometric.to_arrays())
        _model_io.save_npz(path, arrays)

    @classmethod
    def load(cls, path: str | os.PathLike) -> IRThresholdModel:
        """Read a model written by :meth:`save` (clear error for a wrong or corrupt file)."""
        a = _model_io.open_model(path, KIND)
        # files written before the relative mode existed are absolute-mode models
        rel = [float(v) for v in a["relative"]] if "relative" in a else [Z_CAP, 2.0, 0.0]
        rel += [0.0] * (4 - len(rel))  # files before plateau_min: no minimum
        return cls(
            anfis=ANFIS.from_arrays(a),
            t_min=float(a["t_min"]),
            core_level=float(a["core_level"]),
            core_min=int(a["core_min"]),
            mode=str(a["mode"]) if "mode" in a else "absolute",
            core_z=rel[0],
            plateau_levels=rel[1],
            plateau_bonus=rel[2],
            plateau_min=int(rel[3]),
            radiometric=RadiometricRule.from_arrays(a),
            **_model_io.common_fields(a),
        )


def train_ir_threshold(
    images: Sequence[np.ndarray],
    masks: Sequence[np.ndarray],
    *,
    mode: str = "relative",
    n_mfs: int = 3,
    epochs: int = 150,
    lr: float = 0.02,
    ridge: float = 1e-3,
    val_fraction: float = 0.3,
    seed: int = 0,
    correction: Correction | None = None,
    min_area: int = 4,
    core_min: int = 3,
    pf_target: float | None = None,
    groups: Sequence[str] | None = None,
    confirm_val: tuple[Sequence[np.ndarray], Sequence[np.ndarray], Sequence[str]] | None = None,
    meta: dict | None = None,
) -> IRThresholdModel:
    """Train the ANFIS threshold selector of paper §3.1.2 from infrared image/mask pairs.

    Expert thresholds come from :func:`best_threshold`; the ANFIS is trained by hybrid learning
    on a training split with early stopping on the validation split (images held out), whose
    RMSE (grey levels, or ``log(1 + z)`` in relative mode) is recorded in ``meta``. The region
    confirmation is then chosen on the validation images: absolute mode as in
    :func:`aiip.visual_lut.train_visual_lut`, best object P_D with P_F <= ``pf_target``
    (default 0.03); relative mode ``core_z``, plateau width and bonus by
    :func:`aiip.ir_levels.choose_relative_levels` over the validation frames' ``groups``
    (``"fixed"`` fixed-gain, ``"agc"`` through an AGC, any other name e.g. real frames;
    default all ``"fixed"``): the best mean ``P_D - P_F`` over the groups (with
    ``pf_target``: first P_F <= ``pf_target`` on every group but ``"agc"``), on the validation
    split plus ``confirm_val`` (images, masks, groups; frames never trained on) if given.

    Examples
    --------
    >>> from uav_sim.imagesets import make_set
    >>> imgs, masks = make_set(40, "ir", seed=3, agc="signal")
    >>> model = train_ir_threshold(imgs, masks, epochs=20, groups=["agc"] * 40)
    >>> model.mode, model.meta["rules"]
    ('relative', 27)
    """
    if mode not in MODES:
        raise ValueError(f"mode: expected one of {MODES}, got {mode!r}")
    n = len(images)
    group_of = ["fixed"] * n if groups is None else [str(g) for g in groups]
    if len(group_of) != n:
        raise ValueError(f"images/groups: counts differ, {n} vs {len(group_of)}")
    if n < 4:
        raise ValueError(f"images: need at least 4 pairs, got {n}")
    if len(masks) != n:
        raise ValueError(f"images/masks: counts differ, {n} vs {len(masks)}")
    images = [check_gray(img, f"images[{k}]") for k, img in enumerate(images)]
    best = [best_threshold(img, m) for img, m in zip(images, masks, strict=True)]
    has_fire = np.array([check_mask(m).any() for m in masks])
    if not has_fire.any():
        raise ValueError("training set has no fire pixels: cannot learn a fire threshold")
    if mode == "relative":
        stats = [frame_stats(img) for img in images]
        X = np.array(
            [relative_features(img, stats=st) for img, st in zip(images, stats, strict=True)]
        )
        z_best = np.array(
            [(b[0] - st.median) / st.scale for b, st in zip(best, stats, strict=True)]
        )
        z_top = np.array([(st.top - st.median) / st.scale for st in stats])
        z_fire = float(np.median(z_best[has_fire]))
        z = np.clip(np.where(has_fire, z_best, np.maximum(z_top, z_fire)), 0.0, Z_CAP)
        y = np.log1p(z)
        t_min = float(np.clip(z_best[has_fire].min(), 0.0, Z_CAP))
    else:
        X = np.array([histogram_features(img) for img in images])
        t_fire = np.median([b[0] for b, f in zip(best, has_fire, strict=True) if f])
        y = np.array(
            [
                b[0] if f else max(float(img.max()), t_fire)
                for b, f, img in zip(best, has_fire, images, strict=True)
            ],
            dtype=np.float64,
        )
        t_min = float(y[has_fire].min())
    order = np.random.default_rng(seed).permutation(n)
    n_val = min(n - 2, max(2, int(round(val_fraction * n))))
    val, train = order[:n_val], order[n_val:]
    net = ANFIS.init(X[train], n_mfs=n_mfs)
    hist = net.fit(
        X[train], y[train], epochs=epochs, lr=lr, ridge=ridge, X_val=X[val], y_val=y[val]
    )
    info = dict(meta or {})
    info.update(
        mode=mode,
        train_images=int(train.size),
        val_images=int(val.size),
        n_mfs=n_mfs,
        rules=net.n_rules,
        features=list(RELATIVE_FEATURE_NAMES if mode == "relative" else FEATURE_NAMES),
        train_rmse=float(min(hist["train_rmse"])),
        val_rmse=float(min(hist["val_rmse"])),
        seed=seed,
    )
    model = IRThresholdModel(
        anfis=net,
        t_min=t_min,
        mode=mode,
        correction=correction or Correction(),
        min_area=min_area,
    )
    if core_min <= 0:
        return replace(model, meta=info)
    if mode == "absolute":
        finals = [
            confirm_regions(
                binary_correction(model.segment(images[i]), model.correction),
                None,
                min_area=min_area,
            )
            for i in val
        ]
        pf_target = 0.03 if pf_target is None else pf_target
        level, roc = choose_core_level(
            finals,
            [images[i] for i in val],
            [check_mask(masks[i]) for i in val],
            core_min=core_min,
            pf_target=pf_target,
            candidates=np.arange(150.0, 256.0),
        )
        model = replace(model, core_level=level, core_min=core_min)
        k = int(np.argmin(np.abs(roc["level"] - level)))
        info.update(val_object_pd=float(roc["pd"][k]), val_object_pf=float(roc["pf"][k]))
    else:
        v_images = [images[i] for i in val]
        v_masks = [check_mask(masks[i]) for i in val]
        v_groups = [group_of[i] for i in val]
        if confirm_val is not None:  # more validation frames for the three levels
            e_images, e_masks, e_groups = confirm_val
            v_images, v_masks = v_images + list(e_images), v_masks + list(e_masks)
            v_groups = v_groups + [str(g) for g in e_groups]
        model, levels = confirm_relative(
            replace(model, core_min=core_min), v_images, v_masks, v_groups, pf_target=pf_target
        )
        info.update(levels, confirm_val_images=len(v_images))
    info["pf_target"] = pf_target
    return replace(model, meta=info)
