"""Infrared fire segmentation by training-based threshold selection (paper §3.1.2).

After Martínez-de Dios & Ollero (2004): features of the image's grey-level histogram feed an
ANFIS (:mod:`aiip.anfis`) trained to output the threshold an expert would choose. Here the
"expert" threshold of a training image is the one that best separates its ground-truth mask
(largest IoU of ``img > t`` against the mask, all 256 thresholds at once from cumulative
histograms).

**Relative to each frame.** Most drone thermal cameras stream 8-bit frames scaled by automatic
gain control (AGC): the same fire is at 255 in one frame and at 140 in the next, and the
background may sit anywhere. Every level here is therefore measured against the frame's own
statistics: ``z = (grey - median) / scale`` with ``scale = IQR / 1.349`` (at least one grey
level), from the frame's histogram (of its ``valid`` pixels); a linear gain and offset leave
``z`` unchanged. The ANFIS predicts the threshold in ``z`` (as ``log(1 + z)``).

**Confirmation.** A region is a fire alarm only if at least ``core_min`` of its pixels, and at
least the share ``core_share`` of them, are *core* pixels: on the frame's top plateau (within
``plateau_frac`` of the median-to-maximum span, or ``plateau_levels`` grey levels of JPEG and
sensor noise, below the frame's maximum: a sensor saturated by fire gives a flat top wherever
the AGC puts it) or at ``z >= strong_z`` (a fire the sensor
resolves without saturating, or whose plateau the JPEG has smeared, stands out from the terrain
by more robust units than a warm roof). A sun-heated roof is textured, so only a small share of
it reaches the plateau. ``core_share`` and ``strong_z`` are chosen together on validation
frames. No absolute grey level anywhere.
Radiometric frames (16-bit counts or float temperatures) take the physical rule of
:mod:`aiip.radiometric` instead.

Features (few and informative, so the grid partition's ``m ** n`` rules stay trainable), all in
[0, 1] and invariant to gain and offset:

1. ``tail``: ``z`` of the 99.5th percentile (mapped by ``log(1 + z) / log(256)``): how far the
   brightest structures stand out.
2. ``top``: ``z`` of the frame's maximum, mapped the same way.
3. ``plateau``: log10 of the share of pixels within 5 % of the median-to-maximum span (at least
   ``PLATEAU_LEVELS``) below the maximum, mapped from [-5, 0] to [0, 1]: the mass of a
   saturated (or near-saturated) top, which a fire fills and a speck of noise does not.

A frame without fire has no best threshold; its training target is
``max(z(max(img)), median fire threshold)``: "stay above everything in this frame".
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from aiip import _model_io
from aiip._checks import check_gray, check_mask
from aiip.anfis import ANFIS
from aiip.binary import Correction, binary_correction, confirm_regions
from aiip.characterization_table import CharacterizationTable
from aiip.radiometric import RadiometricRule
from comets_core.pairs import check_pairs

__all__ = [
    "FEATURE_NAMES",
    "FrameStats",
    "frame_stats",
    "IRThresholdModel",
    "best_threshold",
    "histogram_features",
    "iou",
    "otsu_threshold",
    "train_ir_threshold",
]

KIND = "ir_anfis"
FEATURE_NAMES = ("tail", "top", "plateau")


#: Grey levels over which JPEG and sensor noise spread a saturated (flat) area: the least
#: width of a frame's top plateau (a property of 8-bit coding, not a fire level).
PLATEAU_LEVELS = 4.0
#: ``log(1 + z)`` of this ``z`` maps to 1 (a one-level scale cannot exceed 255).
_Z_CAP = 255.0


def _histogram(img: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    m = None if valid is None else np.ascontiguousarray(valid).view(np.uint8)
    return cv2.calcHist([img], [0], m, [256], [0, 256]).ravel().astype(np.float64)


@dataclass(frozen=True)
class FrameStats:
    """Robust level and scale of one frame (grey levels), and its brightest level."""

    median: float
    scale: float
    top: float

    def z(self, level: np.ndarray | float) -> np.ndarray | float:
        """Grey level(s) in the frame's robust units."""
        return (np.asarray(level, np.float64) - self.median) / self.scale

    def grey(self, z: float) -> float:
        """The grey level at robust level ``z``."""
        return self.median + z * self.scale


def _stats_from_hist(h: np.ndarray) -> FrameStats:
    n = h.sum()
    if n == 0:
        return FrameStats(0.0, 1.0, 0.0)
    cdf = np.cumsum(h) / n
    p25, p50, p75 = (float(np.searchsorted(cdf, q)) for q in (0.25, 0.5, 0.75))
    top = float(np.flatnonzero(h).max())
    return FrameStats(p50, max((p75 - p25) / 1.349, 1.0), top)


def frame_stats(img: np.ndarray, valid: np.ndarray | None = None) -> FrameStats:
    """Median, robust scale (IQR / 1.349, at least 1) and maximum of an 8-bit frame's
    ``valid`` pixels (all when None)."""
    img = check_gray(img)
    if valid is not None:
        valid = check_mask(valid, img.shape, "valid")
    return _stats_from_hist(_histogram(img, valid))


def _zmap(z: float) -> float:
    return float(np.clip(np.log1p(max(z, 0.0)) / np.log1p(_Z_CAP), 0.0, 1.0))


def histogram_features(img: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    """Gain- and offset-invariant histogram features (3,) of an 8-bit IR frame (module notes).

    ``valid`` (bool HxW) restricts the histogram to those pixels, e.g. to leave out burned-in
    on-screen graphics that would otherwise pose as a saturated tail.
    """
    img = check_gray(img)
    if valid is not None:
        valid = check_mask(valid, img.shape, "valid")
    h = _histogram(img, valid)
    n = h.sum()
    if n == 0:  # nothing valid: a neutral, fire-free histogram
        return np.array([0.0, 0.0, 0.0])
    st = _stats_from_hist(h)
    cdf = np.cumsum(h) / n
    tail = float(np.searchsorted(cdf, 0.995))
    cut = int(np.ceil(st.top - max(0.05 * max(st.top - st.median, 0.0), PLATEAU_LEVELS)))
    share = h[min(cut, 255) :].sum() / n
    plateau = (np.clip(np.log10(share + 1e-5), -5.0, 0.0) + 5.0) / 5.0
    return np.array([_zmap(float(st.z(tail))), _zmap(float(st.z(st.top))), plateau])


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
        Maps :func:`histogram_features` to ``log(1 + z_t)``, the threshold in the frame's robust
        units (module notes).
    t_min : float
        Lowest threshold (``z``) the model may output (the lowest expert threshold seen in
        training, a guard against extrapolation on unusual histograms).
    core_min, core_share, plateau_frac, strong_z : int, float, float, float
        Region confirmation (module notes): ``core_min`` core pixels and the share
        ``core_share`` of the region (chosen on validation frames); core pixels lie within
        ``plateau_frac`` of the median-to-maximum span below the frame's maximum, or at
        ``z >= strong_z``.
    radiometric : RadiometricRule
        Physical thresholds used for radiometric (non-8-bit) frames.
    correction, min_area, characterization, meta : as in :class:`aiip.visual_lut.VisualLUT`.
    """

    anfis: ANFIS
    t_min: float = 0.0
    core_min: int = 0
    core_share: float = 0.0
    plateau_frac: float = 0.02
    plateau_levels: float = PLATEAU_LEVELS
    strong_z: float = 30.0
    radiometric: RadiometricRule = field(default_factory=RadiometricRule)
    correction: Correction = field(default_factory=Correction)
    min_area: int = 4
    characterization: CharacterizationTable | None = None
    meta: dict = field(default_factory=dict)

    @property
    def sensor(self) -> str:
        return "ir"

    def threshold_z(self, img: np.ndarray, valid: np.ndarray | None = None) -> float:
        """Threshold of one 8-bit frame in its robust units (fire is ``z > t``)."""
        y = float(self.anfis.predict(histogram_features(img, valid)[None])[0])
        return max(float(np.expm1(np.clip(y, 0.0, np.log1p(_Z_CAP)))), self.t_min)

    def threshold(self, img: np.ndarray, valid: np.ndarray | None = None) -> float:
        """Grey-level threshold predicted for one 8-bit frame (fire is ``img > t``)."""
        st = frame_stats(img, valid)
        return float(np.clip(st.grey(self.threshold_z(img, valid)), 0.0, 255.0))

    def segment(self, img: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
        """Raw fire mask (bool HxW) of an infrared frame (§3.1.2)."""
        return self.segment_core(img, valid)[0]

    def segment_core(
        self, img: np.ndarray, valid: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Raw fire mask and the confirmation (core) mask of one frame (levels from the
        ``valid`` pixels' statistics; the masks themselves are not restricted here).

        8-bit frames (AGC) use the relative rule; uint16 / float frames are radiometric and
        use :attr:`radiometric`.
        """
        if isinstance(img, np.ndarray) and img.ndim == 2 and img.dtype != np.uint8:
            return self.radiometric.segment_core(img)
        img = check_gray(img)
        st = frame_stats(img, valid)
        t = float(np.clip(st.grey(self.threshold_z(img, valid)), 0.0, 255.0))
        _, raw = cv2.threshold(img, int(np.floor(t)), 1, cv2.THRESH_BINARY)
        if self.core_min <= 0 and self.core_share <= 0:
            return raw.view(bool), None
        return raw.view(bool), self.core_mask(img, st)

    def core_mask(self, img: np.ndarray, st: FrameStats | None = None) -> np.ndarray:
        """Core pixels of an 8-bit frame: its top plateau, or ``z >= strong_z``."""
        st = st or frame_stats(img)
        span = max(st.top - st.median, 0.0)
        # the plateau's width: a share of the span, but at least what JPEG and sensor noise
        # spread a saturated area over (a property of 8-bit coding, not a fire level)
        tol = max(self.plateau_frac * span, self.plateau_levels)
        level = min(st.top - tol, st.grey(self.strong_z))
        if span < 1.0:  # a flat frame has no plateau standing out of it
            level = st.grey(self.strong_z)
        level = float(np.ceil(level))
        if level > 255:
            return np.zeros(img.shape, bool)
        _, core = cv2.threshold(img, max(level, 0.0) - 1, 1, cv2.THRESH_BINARY)
        return core.view(bool)

    def save(self, path: str | os.PathLike) -> None:
        """Write the model as ``.npz``."""
        arrays = _model_io.common_arrays(
            KIND, self.correction, self.min_area, self.characterization, self.meta
        )
        arrays.update(self.anfis.to_arrays())
        arrays["t_min"] = np.array(self.t_min)
        arrays["core_min"] = np.array(self.core_min)
        arrays["core_relative"] = np.array(
            [self.core_share, self.plateau_frac, self.strong_z, self.plateau_levels]
        )
        arrays.update(self.radiometric.to_arrays())
        _model_io.save_npz(path, arrays)

    @classmethod
    def load(cls, path: str | os.PathLike) -> IRThresholdModel:
        """Read a model written by :meth:`save` (clear error for a wrong or corrupt file)."""
        a = _model_io.open_model(path, KIND)
        if "core_relative" not in a:
            raise ValueError(
                f"model file {str(path)!r} is an absolute-grey-level IR model of an older "
                "version: retrain it with `comets train --sensor ir`"
            )
        return cls(
            anfis=ANFIS.from_arrays(a),
            t_min=float(a["t_min"]),
            core_min=int(a["core_min"]),
            core_share=float(a["core_relative"][0]),
            plateau_frac=float(a["core_relative"][1]),
            strong_z=float(a["core_relative"][2]),
            plateau_levels=float(a["core_relative"][3]),
            radiometric=RadiometricRule.from_arrays(a),
            **_model_io.common_fields(a),
        )


def choose_core_share(
    model: IRThresholdModel,
    images: Sequence[np.ndarray],
    masks: Sequence[np.ndarray],
    *,
    core_min: int,
    pf_target: float,
    shares: Sequence[float] = tuple(np.round(np.arange(0.0, 0.61, 0.1), 2)),
    strong: Sequence[float] = tuple(np.arange(8.0, 41.0, 4.0)),
) -> tuple[tuple[float, float], dict[str, np.ndarray]]:
    """``(core_share, strong_z)`` with the best validation P_D at P_F <= ``pf_target`` (the
    smallest P_F if none meets it), and the curve ``{"share", "strong_z", "pd", "pf"}``."""
    from aiip.characterize import frame_outcome

    per = []
    for img, m in zip(images, masks, strict=True):
        raw, _ = replace(model, core_min=0, core_share=0.0).segment_core(img)
        corrected = binary_correction(raw, model.correction)
        st = frame_stats(img)
        plateau = replace(model, strong_z=np.inf).core_mask(img, st)
        per.append((corrected, plateau, st.z(img), m))
    rows = []
    for sz in strong:
        cores = [plateau | (z >= sz) for _, plateau, z, _ in per]
        for share in shares:
            objects = found = false = 0
            for (corrected, _, _, m), core in zip(per, cores, strict=True):
                final = confirm_regions(
                    corrected, core, min_area=model.min_area, core_min=core_min, core_share=share
                )
                o, d, f, *_ = frame_outcome(m, final)
                objects, found, false = objects + o, found + d, false + f
            rows.append((share, sz, found / objects if objects else 1.0, false / len(per)))
    a = np.array(rows)
    ok = a[:, 3] <= pf_target
    best = int(np.flatnonzero(ok)[np.argmax(a[ok, 2])]) if ok.any() else int(np.argmin(a[:, 3]))
    curve = {"share": a[:, 0], "strong_z": a[:, 1], "pd": a[:, 2], "pf": a[:, 3]}
    return (float(a[best, 0]), float(a[best, 1])), curve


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
    pf_target: float = 0.05,
    meta: dict | None = None,
) -> IRThresholdModel:
    """Train the ANFIS threshold selector of paper §3.1.2 from 8-bit infrared image/mask pairs.

    Expert thresholds come from :func:`best_threshold` and are expressed in each frame's robust
    units; the ANFIS is trained by hybrid learning on a training split with early stopping on
    the validation split (images held out), whose RMSE (in ``log(1 + z)``) is recorded in
    ``meta``. The confirmation share ``core_share`` is then chosen on the validation images
    (:func:`choose_core_share`).
    """
    n = len(images)
    if n < 4:
        raise ValueError(f"images: need at least 4 pairs, got {n}")
    check_pairs(images, masks)
    X = np.array(
        [histogram_features(check_gray(img, f"images[{k}]")) for k, img in enumerate(images)]
    )
    best = [best_threshold(img, m) for img, m in zip(images, masks, strict=True)]
    has_fire = np.array([check_mask(m).any() for m in masks])
    if not has_fire.any():
        raise ValueError("training set has no fire pixels: cannot learn a fire threshold")
    stats = [frame_stats(img) for img in images]
    z_best = np.array([float(st.z(b[0])) for st, b in zip(stats, best, strict=True)])
    z_top = np.array([float(st.z(st.top)) for st in stats])
    # a frame without fire: stay above everything in it, and no lower than fire frames need
    z = np.where(has_fire, z_best, np.maximum(z_top, float(np.median(z_best[has_fire]))))
    y = np.log1p(np.clip(z, 0.0, _Z_CAP))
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
        target="log(1 + z) of the best threshold, z in the frame's robust units",
        train_rmse=float(min(hist["train_rmse"])),
        val_rmse=float(min(hist["val_rmse"])),
        seed=seed,
    )
    model = IRThresholdModel(
        anfis=net,
        t_min=float(max(z[has_fire].min(), 0.0)),
        correction=correction or Correction(),
        min_area=min_area,
    )
    if core_min > 0:
        (share, strong_z), curve = choose_core_share(
            model,
            [images[i] for i in val],
            [check_mask(masks[i]) for i in val],
            core_min=core_min,
            pf_target=pf_target,
        )
        model = replace(model, core_min=core_min, core_share=share, strong_z=strong_z)
        k = int(np.argmin(np.abs(curve["share"] - share) + np.abs(curve["strong_z"] - strong_z)))
        info.update(
            core_share=share,
            strong_z=strong_z,
            val_object_pd=float(curve["pd"][k]),
            val_object_pf=float(curve["pf"][k]),
            pf_target=pf_target,
        )
    return replace(model, meta=info)
