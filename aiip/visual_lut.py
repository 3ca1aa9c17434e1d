"""Visual fire segmentation by a trained RGB look-up table (paper §3.1.1).

Training (after Kjeldsen & Kender 1996, Phillips et al. 2002, as in the paper): an RGB histogram
gets a Gaussian kernel added at the colour of every pixel marked fire and one subtracted at the
colour of every pixel marked background; thresholding it gives a Boolean table over RGB, and
segmentation is one table lookup per pixel.

Choices the paper leaves open (see docs/segmentation.md):

* **Bins.** RGB is quantized as RGB565: 5 bits of red and blue, 6 of green (bins of 8, 4, 8
  levels; 65 536 cells). ``cv2.cvtColor(RGB2BGR565)`` computes the cell index of a whole frame
  in one memory-bound pass and the 64 kB table stays in cache, so the lookup runs at memory
  speed; green gets the extra bit because it is what separates a yellow core from an orange
  edge. JPEG / sensor noise (several levels) is about a bin anyway.
* **Kernels.** Adding a Gaussian at every pixel equals a histogram of counts smoothed by a
  Gaussian (linearity), which is how it is computed: one ``bincount`` per class plus one
  separable filter, well under a second for millions of pixels.
* **Class imbalance.** Background outnumbers fire by orders of magnitude, so the literal
  add/subtract marks everything background. Each class's histogram is normalized to unit mass
  (``weight`` scales the background one) before subtracting; the score is then
  ``p(c | fire) - weight * p(c | background)`` per colour cell.
* **Weight and threshold.** Chosen together on a validation split of images (never the training
  images): the pair with the best validation P_D among those with validation P_F under a target
  (the detector's purpose is alarms, §3.1.3), read off each weight's pixel precision/recall
  curve; the chosen weight's curve is kept in the model. Only positive thresholds are
  considered, so colours never seen in training stay background.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import cv2
import numpy as np
from scipy.ndimage import gaussian_filter

from aiip import _model_io
from aiip._checks import check_mask, check_rgb
from aiip.binary import Correction, binary_correction, confirm_regions
from aiip.characterization_table import CharacterizationTable
from aiip.confirmation import choose_core_level
from comets_core.pairs import check_pairs

__all__ = ["PRCurve", "VisualLUT", "pr_curve", "rgb_histograms", "train_visual_lut"]

KIND = "visual_lut"
#: Cells of the table over (R, G, B): RGB565.
GRID = (32, 64, 32)
CELLS = 32 * 64 * 32


@dataclass(frozen=True)
class PRCurve:
    """Pixel precision and recall of a score threshold sweep (descending thresholds)."""

    thresholds: np.ndarray
    precision: np.ndarray
    recall: np.ndarray

    def f_beta(self, beta: float = 1.0) -> np.ndarray:
        p, r = self.precision, self.recall
        b2 = beta * beta
        return np.where(p + r > 0, (1 + b2) * p * r / np.maximum(b2 * p + r, 1e-300), 0.0)


def pr_curve(scores: np.ndarray, labels: np.ndarray, max_points: int = 256) -> PRCurve:
    """Precision/recall of ``scores > t`` against bool ``labels`` for t over the score values.

    Only positive thresholds are swept (see module notes). At most ``max_points`` thresholds,
    taken at score quantiles, are returned.
    """
    s = np.asarray(scores, np.float64).ravel()
    y = np.asarray(labels, bool).ravel()
    pos = s > 0
    s, y = s[pos], y[pos]
    n_fire = max(int(np.asarray(labels, bool).sum()), 1)
    if s.size == 0:
        return PRCurve(np.array([np.inf]), np.array([1.0]), np.array([0.0]))
    cand = np.unique(np.quantile(s, np.linspace(0.0, 1.0, max_points), method="lower"))
    # "score > t" with t just below each candidate so that the candidate value itself is in.
    t = np.nextafter(cand, -np.inf)[::-1]
    order = np.sort(s)
    order_fire = np.sort(s[y])
    n_above = s.size - np.searchsorted(order, t, side="right")
    tp = order_fire.size - np.searchsorted(order_fire, t, side="right")
    precision = np.where(n_above > 0, tp / np.maximum(n_above, 1), 1.0)
    return PRCurve(t, precision, tp / n_fire)


def _color_index(img: np.ndarray) -> np.ndarray:
    """RGB565 cell index (uint16 HxW, ``r5 << 11 | g6 << 5 | b5``) of an RGB uint8 image."""
    if img.shape[0] * img.shape[1] <= 4:  # OpenCV may read such tiny arrays as scalars
        r, g, b = (img[..., c].astype(np.uint16) for c in range(3))
        return (r >> 3 << 11) | (g >> 2 << 5) | (b >> 3)
    code = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_RGB2BGR565)
    return code.view(np.uint16)[..., 0]


def rgb_histograms(
    images: Sequence[np.ndarray], masks: Sequence[np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """Colour-cell counts (65 536 RGB565 cells each) of fire and background pixels."""
    if len(images) != len(masks) or len(images) == 0:
        raise ValueError(
            f"images/masks: expected equal non-zero counts, got {len(images)}/{len(masks)}"
        )
    cells = CELLS
    fire = np.zeros(cells, np.float64)
    bg = np.zeros(cells, np.float64)
    for k, (img, mask) in enumerate(zip(images, masks, strict=True)):
        img = check_rgb(img, f"images[{k}]")
        m = check_mask(mask, img.shape, f"masks[{k}]")
        idx = _color_index(img)
        fire += np.bincount(idx[m], minlength=cells)
        bg += np.bincount(idx[~m], minlength=cells)
    return fire, bg


@dataclass
class VisualLUT:
    """A trained RGB fire look-up table (paper §3.1.1) and its detection settings.

    Attributes
    ----------
    score : (32, 64, 32) float32
        Smoothed, class-normalized fire-minus-background histogram over (R, G, B) cells.
    threshold : float
        A colour is fire where ``score > threshold``.
    sigma, weight : training parameters (kernel sigma in RGB levels,
        background weight after normalization).
    pr : PRCurve or None
        Validation precision/recall curve the threshold was chosen from.
    core_table, core_min : (32, 64, 32) bool or None, int
        Region confirmation: a region becomes a fire alarm only with ``core_min`` pixels whose
        colour is in the strict ``core_table`` (flame-core colours; ``core_min=0`` disables it).
    correction, min_area : binary correction and smallest blob (pixels) used by the detector.
    characterization : CharacterizationTable or None
        P_D / P_F against JPEG quality measured for this model (``comets characterize``).
    meta : dict
        How the model was made (command, seed, set sizes).
    """

    score: np.ndarray
    threshold: float
    sigma: float = 8.0
    weight: float = 1.0
    pr: PRCurve | None = None
    core_table: np.ndarray | None = None
    core_min: int = 0
    #: and at least this share of the region's pixels must be core colours (0: any 3 do)
    core_share: float = 0.0
    correction: Correction = field(default_factory=Correction)
    min_area: int = 4
    characterization: CharacterizationTable | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        s = np.asarray(self.score, np.float32)
        if s.shape != GRID:
            raise ValueError(f"VisualLUT.score: expected shape {GRID}, got {s.shape}")
        self.score = s
        self._table = (s.ravel() > self.threshold).astype(np.uint8)
        if self.core_table is None:
            core = np.zeros(s.size, np.uint8)
        else:
            core = np.asarray(self.core_table, bool)
            if core.shape != s.shape:
                raise ValueError(
                    f"VisualLUT.core_table: expected shape {s.shape}, got {core.shape}"
                )
            core = core.ravel().astype(np.uint8)
        # one lookup serves both masks: bit 0 fire colour, bit 1 confirmation (core) colour
        self._both = self._table | (core << 1)

    @property
    def sensor(self) -> str:
        return "visual"

    @property
    def table(self) -> np.ndarray:
        """The Boolean look-up table over (R, G, B) RGB565 cells."""
        return self._table.view(bool).reshape(GRID)

    def with_threshold(self, threshold: float) -> VisualLUT:
        """The same table thresholded at ``threshold``."""
        return replace(self, threshold=float(threshold))

    def scores(self, img: np.ndarray) -> np.ndarray:
        """Per-pixel table score (float32 HxW) of an RGB uint8 image."""
        return self.score.ravel()[_color_index(check_rgb(img))]

    def segment(self, img: np.ndarray) -> np.ndarray:
        """Raw fire mask (bool HxW) of an RGB uint8 image: one table lookup per pixel (§3.1.1)."""
        return np.take(self._table, _color_index(check_rgb(img))).view(bool)

    def segment_core(
        self, img: np.ndarray, valid: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Raw fire mask and confirmation (core) mask, both bool, of one frame (one lookup).

        ``valid`` is accepted for the detector's common interface; a per-pixel table needs no
        frame statistics, so it does not change the lookup.
        """
        idx = _color_index(check_rgb(img))
        if self.core_min <= 0:
            return np.take(self._table, idx).view(bool), None
        both = np.take(self._both, idx)
        return (both & 1).view(bool), np.right_shift(both, 1).view(bool)

    def save(self, path: str | os.PathLike) -> None:
        """Write the model as ``.npz`` (score table, threshold, parameters, PR curve, P_D/P_F)."""
        arrays = _model_io.common_arrays(
            KIND, self.correction, self.min_area, self.characterization, self.meta
        )
        arrays.update(
            score=self.score,
            threshold=np.array(self.threshold),
            sigma=np.array(self.sigma),
            weight=np.array(self.weight),
            core_min=np.array(self.core_min),
            core_share=np.array(self.core_share),
        )
        if self.core_table is not None:
            arrays["core_table"] = np.asarray(self.core_table, bool)
        if self.pr is not None:
            arrays.update(
                pr_thresholds=self.pr.thresholds,
                pr_precision=self.pr.precision,
                pr_recall=self.pr.recall,
            )
        _model_io.save_npz(path, arrays)

    @classmethod
    def load(cls, path: str | os.PathLike) -> VisualLUT:
        """Read a model written by :meth:`save` (clear error for a wrong or corrupt file)."""
        a = _model_io.open_model(path, KIND)
        pr = None
        if "pr_thresholds" in a:
            pr = PRCurve(a["pr_thresholds"], a["pr_precision"], a["pr_recall"])
        return cls(
            score=a["score"],
            threshold=float(a["threshold"]),
            sigma=float(a["sigma"]),
            weight=float(a["weight"]),
            pr=pr,
            core_table=a.get("core_table"),
            core_min=int(a["core_min"]),
            core_share=float(a["core_share"]) if "core_share" in a else 0.0,
            **_model_io.common_fields(a),
        )


def mixed_histograms(
    images: Sequence[np.ndarray],
    masks: Sequence[np.ndarray],
    groups: Sequence[str],
    shares: dict[str, float],
) -> tuple[np.ndarray, np.ndarray]:
    """Fire and background colour histograms as a mixture of per-group unit-mass histograms.

    Two real photos hold a few hundred thousand pixels, a simulated set tens of millions: pooled,
    the simulator would decide every colour. Each group's histograms are normalized to unit
    mass and weighted by its share (groups without fire pixels drop out of the fire mixture).
    """
    fire = np.zeros(CELLS)
    bg = np.zeros(CELLS)
    wf = wb = 0.0
    for g in sorted(set(groups)):
        sel = [k for k, gk in enumerate(groups) if gk == g]
        f, b = rgb_histograms([images[k] for k in sel], [masks[k] for k in sel])
        share = float(shares.get(g, 1.0))
        if f.sum() > 0:
            fire += share * f / f.sum()
            wf += share
        if b.sum() > 0:
            bg += share * b / b.sum()
            wb += share
    return fire / max(wf, 1e-300), bg / max(wb, 1e-300)


def _score_table(fire: np.ndarray, bg: np.ndarray, sigma: float, weight: float) -> np.ndarray:
    if fire.sum() == 0:
        raise ValueError("training set has no fire pixels: cannot train a fire look-up table")
    if bg.sum() == 0:
        raise ValueError("training set has no background pixels")
    shape = GRID
    s = tuple(sigma / (256 / n) for n in GRID)  # kernel sigma in cells, per axis
    pf = gaussian_filter((fire / fire.sum()).reshape(shape), s, mode="constant", truncate=3.0)
    pb = gaussian_filter((bg / bg.sum()).reshape(shape), s, mode="constant", truncate=3.0)
    return (pf - weight * pb).astype(np.float32)


def _choose_visual_share(
    model: VisualLUT,
    val_idx: list[np.ndarray],
    truths: list[np.ndarray],
    shares: Sequence[float],
    pf_target: float,
) -> tuple[float, float, float]:
    """Core share with the best validation P_D at P_F <= ``pf_target`` (object level)."""
    from aiip.characterize import frame_outcome

    per = []
    for idx, t in zip(val_idx, truths, strict=True):
        both = np.take(model._both, idx)
        raw, core = (both & 1).view(bool), np.right_shift(both, 1).view(bool)
        per.append((binary_correction(raw, model.correction), core, t))
    best = None
    for share in shares:
        objects = found = false = 0
        for corrected, core, t in per:
            final = confirm_regions(
                corrected,
                core,
                min_area=model.min_area,
                core_min=model.core_min,
                core_share=share,
            )
            o, d, f, *_ = frame_outcome(t, final)
            objects, found, false = objects + o, found + d, false + f
        pd, pf = found / max(objects, 1), false / max(len(per), 1)
        key = (pf <= pf_target, pd, -pf)
        if best is None or key > best[0]:
            best = (key, float(share), pd, pf)
    return best[1], best[2], best[3]  # type: ignore[index]


def train_visual_lut(
    images: Sequence[np.ndarray],
    masks: Sequence[np.ndarray],
    *,
    sigma: float = 8.0,
    weights: Sequence[float] = (1.0, 10.0, 100.0, 1000.0, 10000.0),
    val_fraction: float = 0.3,
    beta: float = 1.0,
    core_min: int = 3,
    pf_target: float = 0.01,
    seed: int = 0,
    correction: Correction | None = None,
    min_area: int = 4,
    meta: dict | None = None,
    groups: Sequence[str] | None = None,
    group_shares: dict[str, float] | None = None,
    prior: np.ndarray | None = None,
    prior_weight: float = 0.0,
    threshold: float | None = None,
    core_weights: Sequence[float] | None = None,
    core_sigma: float | None = None,
    core_group_shares: dict[str, float] | None = None,
    core_shares: Sequence[float] = (0.0,),
    core_val_groups: Sequence[str] | None = None,
) -> VisualLUT:
    """Train the RGB look-up table of paper §3.1.1 from image/mask pairs.

    Two tables come from the same fire/background histograms: the segmentation table (the
    paper's; its weight and threshold give the best pixel F-beta on the validation images, so
    blobs have the right extent for C_o) and a stricter confirmation table (its weight and level
    give the best validation P_D with validation P_F <= ``pf_target``, fire objects and images as
    in §3.1.3): a segmented region is an alarm only with ``core_min`` confirmation pixels.

    Parameters
    ----------
    images, masks : sequences of RGB uint8 HxWx3 and HxW bool (non-zero = fire)
        Training pairs, ideally compressed as the channel compresses them (paper §6).
    sigma : float
        Standard deviation of the added/subtracted Gaussian kernel, in RGB levels.
    weights : sequence of float
        Candidate weights of the (unit-mass) background histogram against the (unit-mass) fire one.
    val_fraction : float
        Share of the images held out for the choices above (0 < f < 1).
    beta : float
        F-beta of the segmentation threshold (beta < 1 favours precision).
    core_min, pf_target : int, float
        Region confirmation; ``core_min=0`` disables it.
    seed : int
        Seed of the train/validation split.
    groups, group_shares : per-image group names and each group's share of the colour
        histograms (:func:`mixed_histograms`; e.g. real photos against simulated frames).
    prior, prior_weight : a fire-colour prior over the cells (e.g.
        :func:`aiip.colour_rule.chen_cells`) mixed into the fire histogram with that weight:
        colours a flame can have but the few training photos do not show keep some evidence.
    threshold : float, optional
        A fixed segmentation threshold instead of the validation choice (0 with one weight w:
        the Bayes decision "fire where p(c | fire) > w p(c | background)"), for training sets
        whose validation split cannot represent the photos the model will see.
    core_weights : sequence of float, optional
        Candidate weights of the confirmation table (default: ``weights``).
    core_sigma : float, optional
        Kernel of the confirmation table (default ``sigma``): the segmentation table may be
        smoothed widely to generalize from few photos while flame-core colours stay sharp.
    core_group_shares : dict, optional
        Group shares of the confirmation table's histograms (default ``group_shares``).
    core_shares : sequence of float
        Candidate shares of core colours a region needs (chosen on validation with the
        confirmation table): a permissive segmentation table grows regions on paint that a few
        core-coloured pixels would otherwise confirm.
    core_val_groups : sequence of str, optional
        Groups whose validation images choose the confirmation (default: all). Hand-drawn masks
        of a few real photos leave flame-coloured glow and steam outside the fire; as
        validation "false alarms" they would make the confirmation reject simulated fires.
    """
    n = len(images)
    if n < 2:
        raise ValueError(f"images: need at least 2 pairs (train + validation), got {n}")
    if len(masks) != n:
        raise ValueError(f"images/masks: counts differ, {n} vs {len(masks)}")
    if not 0 < val_fraction < 1:
        raise ValueError(f"val_fraction: expected 0 < f < 1, got {val_fraction}")
    weights = [float(w) for w in np.atleast_1d(weights)]
    if sigma <= 0 or beta <= 0 or not weights or min(weights) <= 0:
        raise ValueError("sigma, beta and weights must be positive")
    correction = correction or Correction()
    order = np.random.default_rng(seed).permutation(n)
    n_val = min(n - 1, max(1, int(round(val_fraction * n))))
    val, train = order[:n_val], order[n_val:]
    check_pairs(images, masks)
    if groups is None:
        fire, bg = rgb_histograms([images[i] for i in train], [masks[i] for i in train])
    else:
        if len(groups) != n:
            raise ValueError(f"groups: {len(groups)} for {n} images")
        fire, bg = mixed_histograms(
            [images[i] for i in train],
            [masks[i] for i in train],
            [groups[i] for i in train],
            group_shares or {},
        )
    fire_data = fire  # the confirmation table uses the data only (module notes)
    if prior is not None and prior_weight > 0:
        if not 0 < prior_weight < 1:
            raise ValueError(f"prior_weight: expected 0..1, got {prior_weight}")
        p = np.asarray(prior, np.float64).ravel()
        if p.shape != (CELLS,) or p.sum() <= 0:
            raise ValueError("prior: expected a non-negative array over the 32x64x32 cells")
        fire = (1 - prior_weight) * fire / max(fire.sum(), 1e-300) + prior_weight * p / p.sum()
    truths = [check_mask(masks[i], images[i].shape) for i in val]
    vy = np.concatenate([t.ravel() for t in truths])
    val_idx = [_color_index(check_rgb(images[i])) for i in val]
    core_weights = [float(w) for w in (core_weights if core_weights is not None else weights)]
    scores = {w: _score_table(fire, bg, sigma, w) for w in weights}
    c_sigma = sigma if core_sigma is None else float(core_sigma)
    fire_c, bg_c = fire_data, bg
    if groups is not None and core_group_shares is not None:
        fire_c, bg_c = mixed_histograms(
            [images[i] for i in train],
            [masks[i] for i in train],
            [groups[i] for i in train],
            core_group_shares,
        )
    core_scores = {w: _score_table(fire_c, bg_c, c_sigma, w) for w in core_weights}

    seg = None
    for w in weights:
        score = scores[w]
        curve = pr_curve(np.concatenate([score.ravel()[i].ravel() for i in val_idx]), vy)
        j = int(np.argmax(curve.f_beta(beta)))
        if seg is None or curve.f_beta(beta)[j] > seg[3]:
            seg = (w, curve, j, float(curve.f_beta(beta)[j]))
    w_seg, curve, j, _ = seg  # type: ignore[misc]
    t_seg = float(curve.thresholds[j])
    if threshold is not None:
        t_seg = float(threshold)
        j = int(np.argmin(np.abs(curve.thresholds - t_seg)))
    info = dict(meta or {})
    info.update(
        train_images=int(train.size),
        val_images=int(val.size),
        train_fire_pixels=int(sum(np.count_nonzero(masks[i]) for i in train)),
        train_background_pixels=int(
            sum(np.size(masks[i]) - np.count_nonzero(masks[i]) for i in train)
        ),
        seed=seed,
        beta=beta,
        weight=w_seg,
        val_precision=float(curve.precision[j]),
        val_recall=float(curve.recall[j]),
    )
    model = VisualLUT(
        scores[w_seg],
        threshold=t_seg,
        sigma=sigma,
        weight=w_seg,
        pr=curve,
        correction=correction,
        min_area=min_area,
    )
    if core_min > 0:
        c_val = [
            k
            for k, i in enumerate(val)
            if core_val_groups is None or groups is None or groups[i] in core_val_groups
        ]
        if not c_val:
            raise ValueError(f"core_val_groups {core_val_groups}: no validation image in them")
        val_idx = [val_idx[k] for k in c_val]
        truths = [truths[k] for k in c_val]
        finals = [
            confirm_regions(
                binary_correction(np.take(model._table, idx).view(bool), correction),
                None,
                min_area=min_area,
            )
            for idx in val_idx
        ]
        conf = None
        for w in core_weights:
            score = core_scores[w]
            evid = [score.ravel()[idx] for idx in val_idx]
            # positive levels only: colours never seen in training (score 0) never confirm
            pos = np.concatenate([e[f] for e, f in zip(evid, finals, strict=True)])
            pos = pos[pos > 0]
            if pos.size == 0:
                continue
            cand = np.unique(np.quantile(pos, np.linspace(0, 1, 200)))
            level, roc = choose_core_level(
                finals, evid, truths, core_min=core_min, pf_target=pf_target, candidates=cand
            )
            k = int(np.argmin(np.abs(roc["level"] - level)))
            pd, pf = float(roc["pd"][k]), float(roc["pf"][k])
            key = (pf <= pf_target, pd, -pf)
            if conf is None or key > conf[0]:
                conf = (key, w, level, pd, pf)
        if conf is None:
            raise ValueError("validation images have no segmented region: cannot set confirmation")
        _, w_conf, level, pd, pf = conf
        # "score > level" must include the chosen level itself
        core = (core_scores[w_conf].ravel() > np.nextafter(level, -np.inf)).reshape(GRID)
        model = replace(model, core_table=core, core_min=core_min)
        share, pd, pf = _choose_visual_share(model, val_idx, truths, core_shares, pf_target)
        model = replace(model, core_share=share)
        info.update(
            core_weight=w_conf,
            core_level=level,
            core_share=share,
            val_object_pd=pd,
            val_object_pf=pf,
            pf_target=pf_target,
        )
    model.meta = info
    return model
