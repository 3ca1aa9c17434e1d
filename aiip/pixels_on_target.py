"""P_D of the fire detector against the fire's size in pixels (for eq. 12's geometric P_D).

The detector confirms a region only with ``min_area`` pixels and ``core_min`` core pixels
(:mod:`aiip.binary`), so a fire's chance to be found depends on how many pixels it covers. Each
true fire object (a connected component of a truth mask) counts as found when the detector's
mask overlaps it; objects are binned by their pixel area, and a logistic curve in ``ln n``,
``P_D(n) = P_D∞ / (1 + (n50 / n)^(1/w))``, is fitted by maximum likelihood. ``dacle`` uses
``n50`` and ``w`` (:class:`dacle.detectability.Detectability`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import cv2
import numpy as np

DEFAULT_EDGES = (1, 2, 4, 6, 8, 12, 16, 24, 32, 64, 128, 100000)


@dataclass(frozen=True)
class PixelCurve:
    """Object-level P_D per pixel-area bin, and the fitted logistic."""

    edges: tuple[int, ...]
    objects: tuple[int, ...]
    found: tuple[int, ...]
    n50: float
    width: float
    pd_max: float

    def rows(self) -> list[dict[str, float]]:
        out = []
        for lo, hi, n, k in zip(
            self.edges[:-1], self.edges[1:], self.objects, self.found, strict=True
        ):
            out.append(
                {"pixels_from": lo, "pixels_to": hi, "objects": n, "pd": k / n if n else None}
            )
        return out

    def to_dict(self) -> dict[str, object]:
        return {"bins": self.rows(), "n50": self.n50, "width": self.width, "pd_max": self.pd_max}


def object_sizes(
    truths: Sequence[np.ndarray], detected: Sequence[np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """Pixel areas of every true fire object and whether the detector's mask touches it."""
    sizes, found = [], []
    for truth, det in zip(truths, detected, strict=True):
        t = np.ascontiguousarray(truth, dtype=np.uint8)
        n, labels, stats, _ = cv2.connectedComponentsWithStats(t, connectivity=8)
        if n <= 1:
            continue
        hit = np.bincount(labels[np.asarray(det, dtype=bool)], minlength=n) > 0
        sizes.append(stats[1:, cv2.CC_STAT_AREA])
        found.append(hit[1:])
    if not sizes:
        return np.zeros(0), np.zeros(0, dtype=bool)
    return np.concatenate(sizes).astype(float), np.concatenate(found)


def fit_logistic(sizes: np.ndarray, found: np.ndarray) -> tuple[float, float, float]:
    """Maximum-likelihood ``(n50, width, pd_max)`` of the module's curve (grid search)."""
    if len(sizes) == 0:
        return float("nan"), float("nan"), float("nan")
    ln = np.log(np.maximum(sizes, 1.0))
    best = (-np.inf, 0.0, 0.0, 0.0)
    for pd_max in np.linspace(0.8, 1.0, 11):
        for ln50 in np.linspace(0.0, np.log(200.0), 81):
            for w in np.linspace(0.1, 1.5, 29):
                p = pd_max / (1.0 + np.exp(-(ln - ln50) / w))
                p = np.clip(p, 1e-6, 1 - 1e-6)
                ll = float(np.sum(np.where(found, np.log(p), np.log1p(-p))))
                if ll > best[0]:
                    best = (ll, float(np.exp(ln50)), float(w), float(pd_max))
    return best[1], best[2], best[3]


def pd_by_pixels(
    images: Sequence[np.ndarray],
    truths: Sequence[np.ndarray],
    detect: Callable[[np.ndarray], np.ndarray],
    edges: Sequence[int] = DEFAULT_EDGES,
) -> PixelCurve:
    """P_D against pixels on target of ``detect`` (image → mask) on labelled images."""
    sizes, found = object_sizes(truths, [detect(i) for i in images])
    idx = np.digitize(sizes, edges) - 1
    objects = tuple(int(np.sum(idx == b)) for b in range(len(edges) - 1))
    hits = tuple(int(np.sum(found[idx == b])) for b in range(len(edges) - 1))
    n50, width, pd_max = fit_logistic(sizes, found)
    return PixelCurve(tuple(int(e) for e in edges), objects, hits, n50, width, pd_max)
