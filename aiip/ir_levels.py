"""Choice of the relative infrared confirmation levels on validation frames (paper §3.1.3).

The relative 8-bit rule (:mod:`aiip.ir_relative`) confirms a region when ``core_min`` of its
pixels reach ``core_z`` in evidence ``contrast + plateau_bonus * [on the frame's top plateau]``.
The three levels (``core_z``, ``plateau_levels``, ``plateau_bonus``) are chosen here on
validation frames, with P_D per fire object and P_F per image as in :mod:`aiip.characterize`
(via :func:`aiip.confirmation.region_evidence`), **per group** of frames (fixed-gain simulated,
AGC simulated, a folder of real frames):

* the levels with the best mean over the groups of ``P_D - P_F`` (Youden's index at
  object/image level, each group weighted equally) win;
* optionally (``pf_target``), every group listed in ``pf_groups`` must first keep its
  validation P_F at or under the target, as in :func:`aiip.confirmation.choose_core_level`.

The default is no hard target. AGC frames could not meet one: a fire-free frame whose AGC
clipped a warm roof to 255 and a frame whose AGC clipped a fire are the same pixels. And on
the fixed-gain frames a 3 % target measured on the ~170 fixed-gain frames of a 360-frame
validation split (standard error 1.3 points) flips the choice between a plateau level of 3
and of 7 units, which costs a fifth of the fixed-gain fires (docs/segmentation.md).

The evidence is non-decreasing in the grey level, so a region's ``core_min``-th largest
evidence is the evidence of its ``core_min``-th largest grey level: the levels are found from
one labelling per frame, every candidate at once (vectorized over regions and candidates).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from aiip._checks import check_mask
from aiip.binary import binary_correction, confirm_regions
from aiip.confirmation import region_evidence
from aiip.ir_relative import FrameStats, plateau_pixels

if TYPE_CHECKING:
    from aiip.ir_threshold import IRThresholdModel

__all__ = ["LevelChoice", "ValidationRegions", "choose_relative_levels", "confirm_relative"]

#: Candidates: plateau width (grey levels under the top), plateau bonus and core level (units).
PLATEAU_LEVELS = (0.0, 2.0, 4.0)
#: Candidates for the pixels the frame's top plateau needs before its bonus applies. They start
#: at 10: the top level of a featureless simulated frame after JPEG holds up to ~9 pixels
#: (90th percentile of 300 frames without fire or distractor, q40-80; median 2), and with a
#: bonus there a mission sees that noise maximum confirmed somewhere in a long sweep.
PLATEAU_MIN = (10, 20, 50)
BONUSES = tuple(float(b) for b in np.concatenate([np.arange(0.0, 20.5, 0.5), [25.0, 30.0, 40.0]]))
CORE_Z = np.concatenate([np.arange(1.0, 30.0, 0.25), np.arange(30.0, 160.0, 2.5)])


class LevelChoice(NamedTuple):
    """Chosen levels and the validation rates they give, per group (``{group: (pd, pf)}``)."""

    core_z: float
    plateau_levels: float
    plateau_bonus: float
    plateau_min: int
    rates: dict[str, tuple[float, float]]
    feasible: bool


def _reduce_any(ok: np.ndarray, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows of ``ok`` (regions x candidates) OR-ed per distinct key; the distinct keys."""
    if keys.size == 0:
        return np.zeros((0, ok.shape[1]), bool), keys
    order = np.argsort(keys, kind="stable")
    k = keys[order]
    starts = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
    return np.logical_or.reduceat(ok[order], starts, axis=0), k[starts]


@dataclass(frozen=True)
class ValidationRegions:
    """The candidate regions of a validation set, labelled once (see :meth:`build`)."""

    names: tuple[str, ...]  # group names
    img: np.ndarray  # frame of each region
    group: np.ndarray  # group index of each frame
    contrast: np.ndarray  # core_min-th grey level's contrast (-inf: region too small)
    level: np.ndarray  # core_min-th grey level, relative to the frame's top
    true: np.ndarray  # region touches fire
    obj_key: np.ndarray  # (frame, object) it touches, unique over the set
    stride: int
    n_obj: np.ndarray  # fire objects per group
    n_img: np.ndarray  # frames per group
    plateau_px: dict[float, np.ndarray]  # per plateau width: each region's frame's plateau size

    @classmethod
    def build(
        cls,
        finals: Sequence[np.ndarray],
        images: Sequence[np.ndarray],
        truths: Sequence[np.ndarray],
        stats: Sequence[FrameStats],
        groups: Sequence[str],
        core_min: int,
        plateau_levels: Sequence[float] = PLATEAU_LEVELS,
    ) -> ValidationRegions:
        """Label each frame's candidate regions once (:func:`aiip.confirmation.region_evidence`
        with the grey level as evidence) and keep what every candidate level needs."""
        n = len(images)
        if not (len(finals) == len(truths) == len(stats) == len(groups) == n) or n == 0:
            raise ValueError("finals/images/truths/stats/groups: need equal, non-zero lengths")
        names = tuple(sorted(set(groups)))
        g_of = np.array([names.index(g) for g in groups])
        img_i, kth, true_r, obj = [], [], [], []
        n_obj = np.zeros(len(names))
        for i, (f, img, t) in enumerate(zip(finals, images, truths, strict=True)):
            k, is_true, o, n_t = region_evidence(f, img, t, core_min)
            img_i.append(np.full(k.size, i))
            kth.append(k)
            true_r.append(is_true)
            obj.append(o)
            n_obj[g_of[i]] += n_t
        img_i, kth = np.concatenate(img_i), np.concatenate(kth)
        true_r, obj = np.concatenate(true_r), np.concatenate(obj)
        big = np.isfinite(kth)
        k0 = np.where(big, kth, 0.0)
        med = np.array([s.median for s in stats])[img_i]
        scale = np.array([s.scale for s in stats])[img_i]
        top = np.array([s.top for s in stats])[img_i]
        stride = int(obj.max(initial=0)) + 1
        return cls(
            names=names,
            img=img_i,
            group=g_of,
            contrast=np.where(big, (k0 - med) / scale, -np.inf),
            level=np.where(big, k0 - top, -np.inf),
            true=true_r,
            obj_key=img_i * stride + obj,
            stride=stride,
            n_obj=n_obj,
            n_img=np.bincount(g_of, minlength=len(names)).astype(float),
            plateau_px={
                float(pl): np.array(
                    [plateau_pixels(img, s.top, pl) for img, s in zip(images, stats, strict=True)]
                )[img_i]
                for pl in plateau_levels
            },
        )

    def rates(
        self, plateau_levels: float, bonus: float, candidates: np.ndarray, plateau_min: int = 0
    ) -> tuple[np.ndarray, np.ndarray]:
        """Validation P_D and P_F (groups x candidates) of one plateau width, bonus and
        plateau minimum (``plateau_levels`` must be one :meth:`build` was given)."""
        on = (self.level >= -plateau_levels) & (
            self.plateau_px[float(plateau_levels)] >= plateau_min
        )
        ev = self.contrast + bonus * on
        ok = ev[:, None] >= np.asarray(candidates, float)[None, :]
        n_g, n_c = len(self.names), ok.shape[1]
        hits, keys = _reduce_any(ok[self.true], self.obj_key[self.true])
        pd = np.zeros((n_g, n_c))
        np.add.at(pd, self.group[keys // self.stride], hits)
        pd = np.where(self.n_obj[:, None] > 0, pd / np.maximum(self.n_obj, 1)[:, None], 1.0)
        fal, imgs = _reduce_any(ok[~self.true], self.img[~self.true])
        pf = np.zeros((n_g, n_c))
        np.add.at(pf, self.group[imgs], fal)
        return pd, pf / self.n_img[:, None]


def choose_relative_levels(
    finals: Sequence[np.ndarray],
    images: Sequence[np.ndarray],
    truths: Sequence[np.ndarray],
    stats: Sequence[FrameStats],
    groups: Sequence[str],
    *,
    core_min: int = 3,
    pf_target: float | None = None,
    pf_groups: Sequence[str] | None = None,
    plateau_levels: Sequence[float] = PLATEAU_LEVELS,
    bonuses: Sequence[float] = BONUSES,
    plateau_mins: Sequence[int] = PLATEAU_MIN,
    candidates: np.ndarray = CORE_Z,
) -> LevelChoice:
    """Confirmation levels of the relative IR rule chosen on validation frames (module notes).

    Parameters
    ----------
    finals, images, truths
        Per validation frame: the corrected, area-filtered mask before confirmation, the uint8
        frame and its ground-truth mask.
    stats
        Per frame, its background statistics (:func:`aiip.ir_relative.background_stats`).
    groups
        Per frame, the name of its group.
    pf_target, pf_groups
        Optional hard target: the groups ``pf_groups`` (default: every group but ``"agc"``)
        must keep their P_F <= ``pf_target``. Without a feasible choice the one with the
        lowest worst P_F among them is taken (``feasible`` False).

    Examples
    --------
    >>> from aiip.ir_relative import background_stats
    >>> img = np.full((20, 20), 50, np.uint8); img[5:8, 5:8] = 200   # a fire
    >>> roof = np.full((20, 20), 50, np.uint8); roof[5:8, 5:8] = 58  # a faint warm patch
    >>> frames = [img, roof]
    >>> finals = [f > 55 for f in frames]
    >>> truths = [img > 55, np.zeros((20, 20), bool)]
    >>> st = [background_stats(f, 55) for f in frames]
    >>> c = choose_relative_levels(finals, frames, truths, st, ["fixed", "fixed"], plateau_mins=[3])
    >>> c.rates["fixed"], c.feasible
    ((1.0, 0.0), True)
    """
    regions = ValidationRegions.build(
        finals, images, truths, stats, groups, core_min, plateau_levels
    )
    names = regions.names
    strict = [g for g in names if g != "agc"] if pf_groups is None else list(pf_groups)
    rows = [names.index(g) for g in strict if g in names]
    best: tuple | None = None
    grid = [(pl, b, pm) for pl in plateau_levels for b in bonuses for pm in plateau_mins]
    for pl, bonus, pmin in grid:
        pd, pf = regions.rates(pl, bonus, candidates, pmin)
        worst = pf[rows].max(axis=0) if rows else np.zeros(candidates.size)
        score = (pd - pf).mean(axis=0)
        feasible = worst <= (np.inf if pf_target is None else pf_target)
        # feasible first, then the best score (or, infeasible, the lowest worst P_F)
        key = np.where(feasible, score, -1.0 - worst)
        j = int(np.argmax(key))
        if best is None or (bool(feasible[j]), float(key[j])) > best[:2]:
            best = (bool(feasible[j]), float(key[j]), pl, bonus, pmin, float(candidates[j]))
            best += (pd[:, j], pf[:, j])
    assert best is not None
    ok_, _, pl, bonus, pmin, level, pd_j, pf_j = best
    rates = {g: (float(pd_j[i]), float(pf_j[i])) for i, g in enumerate(names)}
    return LevelChoice(level, pl, bonus, int(pmin), rates, ok_)


def confirm_relative(
    model: IRThresholdModel,
    images: Sequence[np.ndarray],
    masks: Sequence[np.ndarray],
    groups: Sequence[str],
    *,
    pf_target: float | None = None,
) -> tuple[IRThresholdModel, dict]:
    """``model`` (relative mode, its ANFIS trained) with the confirmation levels chosen on the
    validation ``images`` by :func:`choose_relative_levels`, and what to record in its meta.

    Each frame is segmented by the model, corrected and filtered by area as the detector does;
    its background is the model's (:meth:`aiip.ir_threshold.IRThresholdModel.background`).
    """
    finals = [
        confirm_regions(
            binary_correction(model.segment(img), model.correction), None, min_area=model.min_area
        )
        for img in images
    ]
    choice = choose_relative_levels(
        finals,
        images,
        [check_mask(m) for m in masks],
        [model.background(img) for img in images],
        groups,
        core_min=model.core_min,
        pf_target=pf_target,
    )
    every = np.array(list(choice.rates.values()))
    info = {
        "val_object_pd": float(every[:, 0].mean()),
        "val_object_pf": float(every[:, 1].mean()),
        "val_rates": {g: list(r) for g, r in choice.rates.items()},
        "val_feasible": choice.feasible,
        "core_z": choice.core_z,
        "plateau_levels": choice.plateau_levels,
        "plateau_bonus": choice.plateau_bonus,
        "plateau_min": choice.plateau_min,
    }
    chosen = replace(
        model,
        core_z=choice.core_z,
        plateau_levels=choice.plateau_levels,
        plateau_bonus=choice.plateau_bonus,
        plateau_min=choice.plateau_min,
    )
    return chosen, info
