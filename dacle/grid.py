"""The fire-sensor probability grid and its alarms (paper §4.1.2, eqs. 4-6).

Cells cover the search area (the paper: 310 × 400 m at 1 m², all starting at 0.5). A boolean
fire-sensor reading updates only the cells inside the sensor's field of view, with eq. 5
(detection) or eq. 6 (no detection), ``P_D``/``P_F`` from
:class:`~dacle.sensor_model.FireSensorModel`.
The update is computed on the bounding window of the field-of-view sector only (a few thousand
cells) rather than masking the whole grid. Cells are clamped into ``[p_min, p_max]`` so that the
grid can recover from a run of bad readings, as occupancy grids do.

Alarms: connected cells above 0.7 give an alarm whose position is the region's mean and whose
covariance is the region's second-order moments (plus the spread of one cell and the height
uncertainty, so a one-cell region still has a positive-definite covariance). An alarm keeps its
identity while its region persists (largest overlap with the previous extraction).

Grid indexing: ``p[row, col]``; row ``i`` is northing ``origin_n + (i + 0.5) * cell``, column
``j`` is easting ``origin_e + (j + 0.5) * cell`` (ENU metres, DESIGN §4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import ndimage

from comets_core.messages import FireSensorReading
from dacle.sensor_model import FireSensorModel

_EIGHT = np.ones((3, 3), dtype=bool)


@dataclass(frozen=True)
class GridAlarm:
    """One alarm ``[x_a, C_a, p]`` extracted from the grid (paper §4.1.2, Figure 11 right)."""

    id: int
    t: float
    position: np.ndarray  # [E, N, U]
    cov: np.ndarray  # 3×3
    p: float  # mean cell probability of the region
    n_cells: int


@lru_cache(maxsize=64)
def _edge_rays_cached(h_aperture: float, v_aperture: float, n_edge: int) -> np.ndarray:
    ha, hv = 0.5 * h_aperture, 0.5 * v_aperture
    a_top = np.linspace(-ha, ha, n_edge)
    b_side = np.linspace(-hv, hv, 9)
    A = np.concatenate([a_top, a_top, np.full(9, -ha), np.full(9, ha)])
    B = np.concatenate([np.full(n_edge, -hv), np.full(n_edge, hv), b_side, b_side])
    out = np.stack([np.cos(B) * np.cos(A), np.cos(B) * np.sin(A), np.sin(B)], -1)
    out.setflags(write=False)
    return out


def _edge_rays(h_aperture: float, v_aperture: float, n_edge: int) -> np.ndarray:
    """Boundary rays of the aperture region in the sensor frame (cached per aperture)."""
    return _edge_rays_cached(float(h_aperture), float(v_aperture), int(n_edge))


class FireGrid:
    """Fire probability grid over the search area (eqs. 4-6) with persistent alarm extraction.

    Parameters
    ----------
    origin
        ``(E, N)`` of the grid's south-west corner, metres.
    shape
        ``(rows, cols)`` = (northing cells, easting cells); the paper's grid is ``(400, 310)``.
    cell
        Cell side, metres.
    heights
        Terrain height of the cell centres: a scalar or a ``shape`` array (e.g. sampled from the
        mission DEM), used for the sensor's range and vertical angle.
    model
        ``P_D``/``P_F`` over the field of view.
    p0
        Initial cell probability (0.5: no information, paper §4.1.2).
    p_min, p_max
        Clamping bounds of the cells.
    threshold
        Cells above it form alarm regions (0.7 in the paper).
    height_sigma
        Standard deviation added to the height of an alarm (terrain model error), metres.
    alarm_std
        Horizontal standard deviation (m) added to an alarm's covariance in east and north:
        where in the sensor's footprint the fire lies, which the region's own spread does not
        say (module docstring). 0: the region's moments alone.
    """

    def __init__(
        self,
        origin: tuple[float, float] = (0.0, 0.0),
        shape: tuple[int, int] = (400, 310),
        cell: float = 1.0,
        heights: float | np.ndarray = 0.0,
        model: FireSensorModel | None = None,
        p0: float = 0.5,
        p_min: float = 0.001,
        p_max: float = 0.999,
        threshold: float = 0.7,
        height_sigma: float = 1.0,
        alarm_std: float = 0.0,
    ) -> None:
        rows, cols = (int(s) for s in shape)
        if rows <= 0 or cols <= 0:
            raise ValueError(f"grid shape must be positive, got {shape}")
        if not cell > 0:
            raise ValueError(f"cell size must be positive, got {cell}")
        if not 0.0 < p_min < p0 < p_max < 1.0:
            raise ValueError(f"need 0 < p_min < p0 < p_max < 1, got {p_min}, {p0}, {p_max}")
        self.origin = (float(origin[0]), float(origin[1]))
        self.shape = (rows, cols)
        self.cell = float(cell)
        h = np.asarray(heights, dtype=np.float64)
        if h.ndim == 0:
            h = np.full(self.shape, float(h))
        if h.shape != self.shape or not np.all(np.isfinite(h)):
            raise ValueError(f"heights: expected a finite scalar or {self.shape} array")
        self.heights = h
        self._h_min, self._h_max = float(h.min()), float(h.max())
        self.model = model or FireSensorModel()
        self.p_min, self.p_max, self.threshold = float(p_min), float(p_max), float(threshold)
        self.height_sigma = float(height_sigma)
        if not (math.isfinite(alarm_std) and alarm_std >= 0):
            raise ValueError(f"alarm_std must be a finite non-negative number, got {alarm_std}")
        self.alarm_std = float(alarm_std)
        self.p = np.full(self.shape, float(p0))
        self.e = self.origin[0] + (np.arange(cols) + 0.5) * self.cell  # column centres
        self.n = self.origin[1] + (np.arange(rows) + 0.5) * self.cell  # row centres
        self._ids = np.zeros(self.shape, dtype=np.int64)  # alarm id per cell of the last extraction
        self._next_id = 1
        self.n_updates = 0
        self._relabel = True  # some cell crossed the threshold since the last labelling
        self._cache: tuple[np.ndarray, np.ndarray, list[GridAlarm]] | None = None

    # ------------------------------------------------------------------ field of view

    @staticmethod
    def sensor_axes(r: FireSensorReading) -> np.ndarray:
        """Rows: the sensor's boresight, left and up axes in the world, ``Rz(yaw) Ry(-pitch)``.

        The same yaw/pitch convention as the vehicle body in :mod:`comets_core.frames` (yaw from
        east, counter-clockwise; pitch < 0 looks down).
        """
        cy, sy, cp, sp = math.cos(r.yaw), math.sin(r.yaw), math.cos(r.pitch), math.sin(r.pitch)
        return np.array([[cp * cy, cp * sy, sp], [-sy, cy, 0.0], [-sp * cy, -sp * sy, cp]])

    def window(self, r: FireSensorReading, n_edge: int = 65) -> tuple[slice, slice] | None:
        """Row/column slices bounding the field of view's footprint, or None if off-grid.

        The footprint lies in the intersection of (a) the aperture region between the lowest
        and highest terrain and (b) the ball of ``max_range`` cut by the same heights (a disc).
        The extremes of (a) lie on the segments of its boundary rays: rays along the two
        vertical edges (whose traces are straight lines: their end points suffice) and
        ``n_edge`` rays along each horizontal edge (conic traces: padded by their sagitta).
        Apertures of π or more use the disc alone.
        """
        pos = np.asarray(r.position, dtype=np.float64)
        R = r.max_range
        lo_z, hi_z = self._h_min - pos[2], self._h_max - pos[2]
        d_min = 0.0 if lo_z <= 0.0 <= hi_z else min(abs(lo_z), abs(hi_z))
        if d_min > R:
            return None
        rho = math.sqrt(R * R - d_min * d_min)
        es = [pos[0] - rho, pos[0] + rho]
        ns = [pos[1] - rho, pos[1] + rho]
        if r.h_aperture < math.pi and r.v_aperture < math.pi and d_min > 0.0:
            dz_lo, dz_hi = self._dz_range(r)
            below = hi_z < 0.0
            if (below and dz_lo >= 0.0) or (not below and dz_hi <= 0.0):
                return None  # no ray of the view ever reaches the terrain
            if (below and dz_hi < -1e-9) or (not below and dz_lo > 1e-9):
                # every ray meets the slab at a finite range: bound it by the boundary rays
                d = _edge_rays(r.h_aperture, r.v_aperture, n_edge) @ self.sensor_axes(r)
                ta, tb = lo_z / d[:, 2], hi_z / d[:, 2]
                t0, t1 = np.minimum(ta, tb), np.maximum(ta, tb)
                e = np.concatenate([t0 * d[:, 0], t1 * d[:, 0]])
                n = np.concatenate([t0 * d[:, 1], t1 * d[:, 1]])
                step = r.h_aperture / (n_edge - 1)
                pad = float(t1.max()) * step * step / 4.0 + self.cell
                es = [max(es[0], pos[0] + e.min() - pad), min(es[1], pos[0] + e.max() + pad)]
                ns = [max(ns[0], pos[1] + n.min() - pad), min(ns[1], pos[1] + n.max() + pad)]
        c = self.cell
        j0 = max(int(math.floor((min(es) - self.origin[0]) / c)), 0)
        j1 = min(int(math.ceil((max(es) - self.origin[0]) / c)), self.shape[1])
        i0 = max(int(math.floor((min(ns) - self.origin[1]) / c)), 0)
        i1 = min(int(math.ceil((max(ns) - self.origin[1]) / c)), self.shape[0])
        if j0 >= j1 or i0 >= i1:
            return None
        return slice(i0, i1), slice(j0, j1)

    @staticmethod
    def _dz_range(r: FireSensorReading) -> tuple[float, float]:
        """Exact ``(min, max)`` vertical component of the rays of the aperture region.

        ``dz = cos β cos α sin(pitch) + sin β cos(pitch)``: for a fixed ``α`` a sinusoid in
        ``β`` with its extremes at ``atan2(±cos pitch, ±A)`` (clipped to the aperture), and
        linear in ``A = cos α sin(pitch)``, so ``α = 0`` and ``α = h/2`` bound it.
        """
        sp, cp = math.sin(r.pitch), math.cos(r.pitch)
        ha, hv = 0.5 * r.h_aperture, 0.5 * r.v_aperture
        lo, hi = math.inf, -math.inf
        for alpha in (0.0, ha):
            A = math.cos(alpha) * sp
            for sign in (1.0, -1.0):
                beta = min(max(math.atan2(sign * cp, sign * A), -hv), hv)
                dz = A * math.cos(beta) + cp * math.sin(beta)
                lo, hi = min(lo, dz), max(hi, dz)
        return lo, hi

    def pd_pf(
        self, r: FireSensorReading, rows: slice, cols: slice
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(inside, P_D, P_F)`` of the cells of a window for reading ``r`` (§4.1.2 model).

        Off-axis angles are measured in the sensor frame: ``α = atan2(left, forward)``
        (horizontal) and ``β`` the elevation above the sensor's horizontal plane (vertical).
        """
        ax = self.sensor_axes(r)
        dx = self.e[cols][None, :] - r.position[0]
        dy = self.n[rows][:, None] - r.position[1]
        dz = self.heights[rows, cols] - r.position[2]
        fwd = dx * ax[0, 0] + dy * ax[0, 1] + dz * ax[0, 2]
        left = dx * ax[1, 0] + dy * ax[1, 1]  # the left axis is horizontal
        up = dx * ax[2, 0] + dy * ax[2, 1] + dz * ax[2, 2]
        flat = np.hypot(fwd, left)
        rng = np.sqrt(flat * flat + up * up)
        off_h = np.arctan2(left, fwd)
        off_v = np.arctan2(up, flat)
        inside = (
            (rng <= r.max_range)
            & (np.abs(off_h) <= 0.5 * r.h_aperture)
            & (np.abs(off_v) <= 0.5 * r.v_aperture)
        )
        pd, pf = self.model.pd_pf_inside(rng, off_h, off_v, r.max_range, r.h_aperture, r.v_aperture)
        return inside, pd, pf

    # ------------------------------------------------------------------ update (eqs. 5, 6)

    @staticmethod
    def bayes(p: np.ndarray, detection: bool, pd: np.ndarray, pf: np.ndarray) -> np.ndarray:
        """Eq. 5 (``detection``) or eq. 6 (no detection) on cell probabilities ``p``."""
        if detection:
            num = pd * p
            return num / (num + pf * (1.0 - p))
        num = (1.0 - pd) * p
        return num / (num + (1.0 - pf) * (1.0 - p))

    def update(self, r: FireSensorReading) -> int:
        """Apply one reading to the cells in its field of view; returns how many changed."""
        win = self.window(r)
        self.n_updates += 1
        if win is None:
            return 0
        rows, cols = win
        inside, pd, pf = self.pd_pf(r, rows, cols)
        sub = self.p[rows, cols]
        new = np.clip(self.bayes(sub, r.detection, pd, pf), self.p_min, self.p_max)
        # Region membership changes only when a cell crosses the threshold: remember it so that
        # alarms() can skip the whole-grid labelling otherwise.
        if not self._relabel:
            thr = self.threshold
            self._relabel = bool(np.any(((sub > thr) != (new > thr)) & inside))
        np.copyto(sub, new, where=inside)
        return int(np.count_nonzero(inside))

    def update_masked_whole(self, r: FireSensorReading) -> int:
        """Reference: the same update computed over the whole grid with a mask (benchmark)."""
        rows, cols = slice(0, self.shape[0]), slice(0, self.shape[1])
        inside, pd, pf = self.pd_pf(r, rows, cols)
        new = np.clip(self.bayes(self.p, r.detection, pd, pf), self.p_min, self.p_max)
        np.copyto(self.p, new, where=inside)
        self.n_updates += 1
        self._relabel = True
        return int(np.count_nonzero(inside))

    # ------------------------------------------------------------------ alarms

    def alarms(self, t: float) -> list[GridAlarm]:
        """Connected regions above the threshold as alarms with persistent identities.

        A region takes the id of the previous region it overlaps most (each old id goes to at
        most one region, the one with the largest overlap); a region overlapping none is new.
        """
        if not self._relabel and self._cache is not None:
            return self._refresh_cached(t)
        self._relabel = False
        labels, count = ndimage.label(self.p > self.threshold, structure=_EIGHT)
        ids = np.zeros(count + 1, dtype=np.int64)
        if count:
            mask = labels > 0
            both = mask & (self._ids > 0)
            if np.any(both):
                pair = labels[both].astype(np.int64) * self._next_id + self._ids[both]
                keys, overlap = np.unique(pair, return_counts=True)
                order = np.argsort(-overlap, kind="stable")
                taken: set[int] = set()
                for k in keys[order]:  # loop over region pairs, not cells
                    region, old = int(k // self._next_id), int(k % self._next_id)
                    if ids[region] == 0 and old not in taken:
                        ids[region] = old
                        taken.add(old)
            for region in range(1, count + 1):
                if ids[region] == 0:
                    ids[region] = self._next_id
                    self._next_id += 1
        self._ids = ids[labels]
        if not count:
            self._cache = (np.zeros(0, np.int64), np.zeros(0, np.int64), [])
            return []
        return self._moments(labels, count, ids, t)

    def _refresh_cached(self, t: float) -> list[GridAlarm]:
        """Same regions as last time (no cell crossed the threshold): only ``p`` changes."""
        flat, lab, alarms = self._cache  # type: ignore[misc]
        if not alarms:
            return []
        psum = np.bincount(lab, weights=self.p.ravel()[flat], minlength=len(alarms) + 1)[1:]
        out = [
            GridAlarm(a.id, float(t), a.position, a.cov, float(psum[k] / a.n_cells), a.n_cells)
            for k, a in enumerate(alarms)
        ]
        self._cache = (flat, lab, out)
        return out

    def _moments(
        self, labels: np.ndarray, count: int, ids: np.ndarray, t: float
    ) -> list[GridAlarm]:
        rows_i, cols_j = np.nonzero(labels)
        lab = labels[rows_i, cols_j]
        pts = np.stack(
            [self.e[cols_j], self.n[rows_i], self.heights[rows_i, cols_j]], axis=1
        )  # (M, 3)
        n = np.bincount(lab, minlength=count + 1)[1:].astype(np.float64)
        psum = np.bincount(lab, weights=self.p[rows_i, cols_j], minlength=count + 1)[1:]
        mean = (
            np.stack(
                [np.bincount(lab, weights=pts[:, k], minlength=count + 1)[1:] for k in range(3)], 1
            )
            / n[:, None]
        )
        d = pts - mean[lab - 1]
        second = np.empty((count, 3, 3))
        for a in range(3):
            for b in range(a, 3):
                s = np.bincount(lab, weights=d[:, a] * d[:, b], minlength=count + 1)[1:] / n
                second[:, a, b] = second[:, b, a] = s
        # one cell's own spread (uniform over a square) and the terrain model's height error
        # ... and where in the footprint the fire is (alarm_std, module docstring)
        second[:, 0, 0] += self.cell**2 / 12.0 + self.alarm_std**2
        second[:, 1, 1] += self.cell**2 / 12.0 + self.alarm_std**2
        second[:, 2, 2] += self.height_sigma**2
        out = [
            GridAlarm(
                id=int(ids[k + 1]),
                t=float(t),
                position=mean[k],
                cov=second[k],
                p=float(psum[k] / n[k]),
                n_cells=int(n[k]),
            )
            for k in range(count)
        ]
        self._cache = (rows_i * self.shape[1] + cols_j, lab.astype(np.int64), out)
        return out

    def mark_changed(self) -> None:
        """Force the next :meth:`alarms` to relabel (after writing :attr:`p` directly)."""
        self._relabel = True

    def cell_ids(self) -> np.ndarray:
        """Alarm id per cell of the last :meth:`alarms` call (0: no alarm)."""
        return self._ids

    def mean_probability(self, alarm_id: int) -> float | None:
        """Mean probability over the cells an alarm last covered (None if it never existed)."""
        m = self._ids == alarm_id
        return float(self.p[m].mean()) if np.any(m) else None

    def downsample(self, factor: int) -> np.ndarray:
        """Block-mean of the grid by ``factor`` (for monitoring on the blackboard)."""
        if factor < 1:
            raise ValueError("factor must be >= 1")
        rows, cols = self.shape
        r2, c2 = -(-rows // factor), -(-cols // factor)
        pad = np.full((r2 * factor, c2 * factor), np.nan)
        pad[:rows, :cols] = self.p
        with np.errstate(invalid="ignore"):
            return np.nanmean(pad.reshape(r2, factor, c2, factor), axis=(1, 3))
