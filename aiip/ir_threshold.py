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
from aiip.ir_relative import RelativeRule, frame_z, train_relative_rule
from aiip.radiometric import RadiometricRule

__all__ = [
    "FEATURE_NAMES",
    "IRThresholdModel",
    "RESPONSES",
    "best_threshold",
    "histogram_features",
    "iou",
    "otsu_threshold",
    "train_ir_threshold",
]

KIND = "ir_anfis"
FEATURE_NAMES = ("mode", "tail", "saturated")
#: How a camera's 8-bit grey levels relate to the scene (see :class:`IRThresholdModel`).
RESPONSES = ("intensity", "agc")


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
    """Infrared fire segmentation of one camera (paper §3.1.2) and its detection settings.

    How 8-bit frames are read depends on the camera, as the paper trained per camera
    (``response``): "intensity" for a fixed-gain camera whose grey levels estimate radiation
    intensity (the paper's non-thermal micro-camera, the simulated mission's): the ANFIS
    threshold and confirmation at the sensor's saturation; "agc" for a thermal camera with
    automatic gain: levels relative to each frame (:class:`aiip.ir_relative.RelativeRule`).
    Radiometric (uint16 / float) frames always take the physical :attr:`radiometric` rule.

    Attributes
    ----------
    anfis : ANFIS or None
        Maps :func:`histogram_features` to a threshold in grey levels ("intensity" models).
    t_min : float
        Lowest threshold the model may output (the lowest expert threshold seen in training,
        a guard against extrapolation on unusual histograms).
    core_level, core_min : float, int
        Region confirmation: a region is a fire alarm only with ``core_min`` pixels at or above
        ``core_level`` (fire saturates the non-thermal sensor; warm roofs mostly do not).
    radiometric : RadiometricRule
        Physical thresholds used instead for radiometric (uint16 / float) frames.
    response : str
        "intensity" or "agc" (above).
    relative : RelativeRule
        The levels of "agc" models, in each frame's robust units.
    correction, min_area, characterization, meta : as in :class:`aiip.visual_lut.VisualLUT`.
    """

    anfis: ANFIS | None
    t_min: float = 0.0
    core_level: float = 255.0
    core_min: int = 0
    radiometric: RadiometricRule = field(default_factory=RadiometricRule)
    response: str = "intensity"
    relative: RelativeRule = field(default_factory=RelativeRule)
    correction: Correction = field(default_factory=Correction)
    min_area: int = 4
    characterization: CharacterizationTable | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.response not in RESPONSES:
            raise ValueError(f"response: expected one of {RESPONSES}, got {self.response!r}")
        if self.response == "intensity" and self.anfis is None:
            raise ValueError("an 'intensity' IR model needs its ANFIS threshold selector")

    @property
    def sensor(self) -> str:
        return "ir"

    def threshold(self, img: np.ndarray, valid: np.ndarray | None = None) -> float:
        """Threshold predicted for one frame (fire is ``img > t``), from its ``valid`` pixels
        ("intensity" models)."""
        if self.anfis is None:
            raise ValueError("an 'agc' IR model has no grey-level threshold: see segment_core")
        t = float(self.anfis.predict(histogram_features(img, valid)[None])[0])
        return float(np.clip(t, self.t_min, 255.0))

    def segment(self, img: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
        """Raw fire mask (bool HxW) of an infrared uint8 frame (§3.1.2)."""
        if self.response == "agc":
            return self.relative.segment_core(img, valid)[0]
        t = self.threshold(img, valid)
        _, out = cv2.threshold(img, int(np.floor(t)), 1, cv2.THRESH_BINARY)
        return out.view(bool)

    def segment_core(
        self, img: np.ndarray, valid: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Raw fire mask and the confirmation (core) mask of one frame (threshold from the
        ``valid`` pixels' histogram; the masks themselves are not restricted here).

        8-bit frames take the ANFIS threshold ("intensity") or the frame-relative levels
        ("agc"); uint16 / float frames are radiometric and take the physical rule of
        :attr:`radiometric`.
        """
        if isinstance(img, np.ndarray) and img.ndim == 2 and img.dtype != np.uint8:
            return self.radiometric.segment_core(img)
        if self.response == "agc":
            return self.relative.segment_core(img, valid)
        raw = self.segment(img, valid)
        if self.core_min <= 0:
            return raw, None
        _, core = cv2.threshold(img, float(np.ceil(self.core_level)) - 1, 1, cv2.THRESH_BINARY)
        return raw, core.view(bool)

    def evidence(self, img: np.ndarray) -> np.ndarray:
        """Per-pixel evidence its confirmation level is compared with: the grey level
        ("intensity"), or the level in the frame's robust units ("agc")."""
        return frame_z(img) if self.response == "agc" else check_gray(img)

    def save(self, path: str | os.PathLike) -> None:
        """Write the model as ``.npz``."""
        arrays = _model_io.common_arrays(
            KIND, self.correction, self.min_area, self.characterization, self.meta
        )
        if self.anfis is not None:
            arrays.update(self.anfis.to_arrays())
        arrays["response"] = np.array(self.response)
        arrays.update(self.relative.to_arrays())
        arrays["t_min"] = np.array(self.t_min)
        arrays["core_level"] = np.array(self.core_level)
        arrays["core_min"] = np.array(self.core_min)
        arrays.update(self.radiometric.to_arrays())
        _model_io.save_npz(path, arrays)

    @classmethod
    def load(cls, path: str | os.PathLike) -> IRThresholdModel:
        """Read a model written by :meth:`save` (clear error for a wrong or corrupt file)."""
        a = _model_io.open_model(path, KIND)
        response = str(a["response"]) if "response" in a else "intensity"
        return cls(
            anfis=ANFIS.from_arrays(a) if "anfis_centers" in a else None,
            response=response,
            relative=RelativeRule.from_arrays(a),
            t_min=float(a["t_min"]),
            core_level=float(a["core_level"]),
            core_min=int(a["core_min"]),
            radiometric=RadiometricRule.from_arrays(a),
            **_model_io.common_fields(a),
        )


def train_ir_threshold(
    images: Sequence[np.ndarray],
    masks: Sequence[np.ndarray],
    *,
    n_mfs: int = 3,
    epochs: int = 150,
    lr: float = 0.02,
    ridge: float = 1e-3,
    val_fraction: float = 0.3,
    seed: int = 0,
    correction: Correction | None = None,
    min_area: int = 4,
    core_min: int = 3,
    pf_target: float = 0.03,
    meta: dict | None = None,
    response: str = "intensity",
) -> IRThresholdModel:
    """Train the infrared segmentation of paper §3.1.2 from image/mask pairs of one camera.

    ``response`` "agc" (a thermal camera with automatic gain) chooses the frame-relative levels
    of :func:`aiip.ir_relative.train_relative_rule` on all the pairs; "intensity" (fixed gain)
    trains the ANFIS threshold selector, as follows.

    Expert thresholds come from :func:`best_threshold`; the ANFIS is trained by hybrid learning
    on a training split with early stopping on the validation split (images held out), whose
    RMSE (grey levels) is recorded in ``meta``. The region confirmation level is then chosen on
    the validation images as in :func:`aiip.visual_lut.train_visual_lut`.
    """
    n = len(images)
    if n < 4:
        raise ValueError(f"images: need at least 4 pairs, got {n}")
    if len(masks) != n:
        raise ValueError(f"images/masks: counts differ, {n} vs {len(masks)}")
    if response not in RESPONSES:
        raise ValueError(f"response: expected one of {RESPONSES}, got {response!r}")
    if response == "agc":
        rule, info = train_relative_rule(
            images,
            masks,
            correction=correction or Correction(),
            min_area=min_area,
            core_min=core_min,
            pf_target=pf_target,
        )
        info = {**(meta or {}), **info, "images": n, "pf_target": pf_target, "seed": seed}
        return IRThresholdModel(
            anfis=None,
            response="agc",
            relative=rule,
            core_min=core_min,
            correction=correction or Correction(),
            min_area=min_area,
            meta=info,
        )
    X = np.array(
        [histogram_features(check_gray(img, f"images[{k}]")) for k, img in enumerate(images)]
    )
    best = [best_threshold(img, m) for img, m in zip(images, masks, strict=True)]
    has_fire = np.array([check_mask(m).any() for m in masks])
    if not has_fire.any():
        raise ValueError("training set has no fire pixels: cannot learn a fire threshold")
    t_fire = np.median([b[0] for b, f in zip(best, has_fire, strict=True) if f])
    y = np.array(
        [
            b[0] if f else max(float(img.max()), t_fire)
            for b, f, img in zip(best, has_fire, images, strict=True)
        ],
        dtype=np.float64,
    )
    order = np.random.default_rng(seed).permutation(n)
    n_val = min(n - 2, max(2, int(round(val_fraction * n))))
    val, train = order[:n_val], order[n_val:]
    net = ANFIS.init(X[train], n_mfs=n_mfs)
    hist = net.fit(
        X[train], y[train], epochs=epochs, lr=lr, ridge=ridge, X_val=X[val], y_val=y[val]
    )
    info = dict(meta or {})
    info.update(
        train_images=int(train.size),
        val_images=int(val.size),
        n_mfs=n_mfs,
        rules=net.n_rules,
        features=list(FEATURE_NAMES),
        train_rmse=float(min(hist["train_rmse"])),
        val_rmse=float(min(hist["val_rmse"])),
        seed=seed,
    )
    model = IRThresholdModel(
        anfis=net,
        t_min=float(y[has_fire].min()),
        correction=correction or Correction(),
        min_area=min_area,
    )
    if core_min > 0:
        finals = [
            confirm_regions(
                binary_correction(model.segment(images[i]), model.correction),
                None,
                min_area=min_area,
            )
            for i in val
        ]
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
        info.update(
            val_object_pd=float(roc["pd"][k]),
            val_object_pf=float(roc["pf"][k]),
            pf_target=pf_target,
        )
    return replace(model, meta=info)
