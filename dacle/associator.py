"""Gated nearest-neighbour data association (paper §4.2.2, Feder et al. 1999).

Each measure goes to the nearest alarm (smallest ``d²``) among those its gate accepts. If
several measures from the *same UAV* then land on one alarm, only the nearest is associated
(paper: "the nearest … is chosen as the correct association"); the others are *suppressed*:
they fell inside that alarm's gate, so they are most likely fragments of the same fire in the
same image, and they do not start new tracks. Measures from *different* UAVs may all be
associated to one alarm. Measures no gate accepted start new tracks (eq. 3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Association:
    """Result of :func:`associate_nearest` (``N`` measures)."""

    alarm: np.ndarray  # (N,) alarm index per measure, -1 if none
    d2: np.ndarray  # (N,) its d², NaN if none
    suppressed: np.ndarray  # (N,) bool: gated, but a nearer measure of its UAV took the alarm

    @property
    def unassociated(self) -> np.ndarray:
        """Measures that start new tracks: not associated and not suppressed."""
        return (self.alarm < 0) & ~self.suppressed


def associate_nearest(
    ai: np.ndarray, mj: np.ndarray, d2: np.ndarray, group: np.ndarray, n_measures: int
) -> Association:
    """Nearest-neighbour association from gated pairs (vectorized, no Python loop over pairs).

    Parameters
    ----------
    ai, mj, d2
        Gated pairs from :func:`dacle.hypothesiser.gate`.
    group
        ``(N,)`` integer UAV of each measure (the "same UAV" rule of §4.2.2).
    n_measures
        ``N``.
    """
    alarm = np.full(n_measures, -1, dtype=np.int64)
    dist = np.full(n_measures, np.nan)
    suppressed = np.zeros(n_measures, dtype=bool)
    if ai.size == 0:
        return Association(alarm, dist, suppressed)
    # 1. nearest alarm per measure
    order = np.lexsort((d2, mj))
    first = np.ones(order.size, dtype=bool)
    first[1:] = mj[order][1:] != mj[order][:-1]
    pick = order[first]
    m, a, d = mj[pick], ai[pick], d2[pick]
    # 2. nearest measure per (alarm, UAV)
    g = np.asarray(group, dtype=np.int64)[m]
    order2 = np.lexsort((d, g, a))
    a2, g2 = a[order2], g[order2]
    first2 = np.ones(order2.size, dtype=bool)
    first2[1:] = (a2[1:] != a2[:-1]) | (g2[1:] != g2[:-1])
    win = order2[first2]
    lose = order2[~first2]
    alarm[m[win]] = a[win]
    dist[m[win]] = d[win]
    suppressed[m[lose]] = True
    return Association(alarm, dist, suppressed)
