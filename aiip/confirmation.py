"""Choice of the region-confirmation level on validation images, at object level (§3.1.3).

The pixel threshold of a segmenter is chosen on pixel precision/recall; whether a region becomes
a fire alarm is then decided by its strongest evidence (the ``core_min``-th largest per-pixel
evidence inside it: look-up-table score for visual, grey level for infrared). The level is the
one that maximizes the validation P_D while keeping the validation P_F at or under a target,
with P_D and P_F defined as in :mod:`aiip.characterize`.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

__all__ = ["choose_core_level", "region_evidence"]


def region_evidence(
    final: np.ndarray, evidence: np.ndarray, truth: np.ndarray, core_min: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Per detected region: its ``core_min``-th largest evidence, whether it is a true region,
    and which ground-truth object (label, 0 = none) it overlaps most; plus the object count."""
    n, lab = cv2.connectedComponents(np.ascontiguousarray(final).view(np.uint8), connectivity=8)
    n_t, lab_t = cv2.connectedComponents(np.ascontiguousarray(truth).view(np.uint8), connectivity=8)
    if n <= 1:
        return np.zeros(0), np.zeros(0, bool), np.zeros(0, int), n_t - 1
    sel = lab > 0
    labels, ev, tl = lab[sel], evidence[sel].astype(np.float64), lab_t[sel]
    order = np.lexsort((-ev, labels))
    labels, ev, tl = labels[order], ev[order], tl[order]
    starts = np.searchsorted(labels, np.arange(1, n))
    counts = np.bincount(labels, minlength=n)[1:]
    kth = np.where(counts >= core_min, ev[np.minimum(starts + core_min - 1, ev.size - 1)], -np.inf)
    # ground-truth object each region overlaps (any one; regions rarely span two fires)
    hit = np.zeros(n, int)
    np.maximum.at(hit, labels, tl)
    return kth, hit[1:] > 0, hit[1:], n_t - 1


def choose_core_level(
    finals: Sequence[np.ndarray],
    evidences: Sequence[np.ndarray],
    truths: Sequence[np.ndarray],
    *,
    core_min: int = 3,
    pf_target: float = 0.02,
    candidates: np.ndarray | None = None,
) -> tuple[float, dict[str, np.ndarray]]:
    """Confirmation level with the best validation P_D subject to P_F <= ``pf_target``.

    Returns the level and the object-level curve ``{"level", "pd", "pf"}`` it was chosen from
    (regions are confirmed where their evidence >= level).
    """
    per_image = [
        region_evidence(f, e, t, core_min)
        for f, e, t in zip(finals, evidences, truths, strict=True)
    ]
    all_ev = np.concatenate([p[0] for p in per_image]) if per_image else np.zeros(0)
    all_ev = all_ev[np.isfinite(all_ev)]
    if candidates is None:
        candidates = (
            np.unique(np.quantile(all_ev, np.linspace(0, 1, 200))) if all_ev.size else np.zeros(1)
        )
    n_objects = sum(p[3] for p in per_image)
    pd = np.zeros(candidates.size)
    pf = np.zeros(candidates.size)
    for j, level in enumerate(candidates):
        detected = false_images = 0
        for kth, true_region, obj, _ in per_image:
            ok = kth >= level
            detected += np.unique(obj[ok & true_region]).size
            false_images += bool(np.any(ok & ~true_region))
        pd[j] = detected / n_objects if n_objects else 1.0
        pf[j] = false_images / max(len(per_image), 1)
    feasible = pf <= pf_target
    if feasible.any():
        best = int(np.flatnonzero(feasible)[np.argmax(pd[feasible])])
    else:
        best = int(np.argmin(pf))
    return float(candidates[best]), {"level": np.asarray(candidates, float), "pd": pd, "pf": pf}
