"""Digital elevation map ``D`` of paper §3.2 (eq. 1) and ray casting onto it.

Grid convention (node-registered, like ESRI's ``xllcenter``):

* ``heights[i, j]`` is the terrain height (m, up) at east ``origin[0] + j * resolution`` and
  north ``origin[1] + i * resolution`` in the mission's local ENU frame. **Row 0 is the
  southernmost row** (north grows with the row index, unlike an ESRI file, whose first row is
  the northernmost; :func:`load_dem` flips it).
* ``origin`` is therefore the centre of the lower-left (south-west) cell of an ESRI grid.
* Heights between nodes are bilinear; outside ``[origin, origin + (shape - 1) * resolution]``
  the height is NaN and :meth:`DEM.contains` is ``False``.
* ``utm_origin`` is the UTM (easting, northing) of the local ENU origin ``(0, 0)``, ``utm_zone``
  its zone (for example ``"29N"``, Lousã); ``height_std`` is the 1-σ height error (scalar, or a
  grid like ``heights``), which geolocation propagates through the Unscented Transform.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np


@dataclass(frozen=True)
class DEM:
    """A regular elevation grid in the local ENU frame (module docstring for the convention)."""

    heights: np.ndarray
    origin: tuple[float, float] = (0.0, 0.0)
    resolution: float = 1.0
    height_std: float | np.ndarray = 0.0
    utm_origin: tuple[float, float] | None = None
    utm_zone: str | None = None
    _range: tuple[float, float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        h = np.asarray(self.heights, dtype=np.float64)
        if h.ndim != 2 or h.shape[0] < 2 or h.shape[1] < 2:
            raise ValueError(f"heights: expected a 2-D grid of at least 2×2, got {h.shape}")
        if not np.any(np.isfinite(h)):
            raise ValueError("heights: no finite value")
        res = float(self.resolution)
        if not (math.isfinite(res) and res > 0):
            raise ValueError(f"resolution: expected a positive number of metres, got {res}")
        origin = tuple(float(v) for v in np.asarray(self.origin, dtype=np.float64).ravel())
        if len(origin) != 2 or not all(math.isfinite(v) for v in origin):
            raise ValueError(f"origin: expected finite (E, N), got {self.origin}")
        std = self.height_std
        if np.ndim(std) == 0:
            std = float(std)
            if not (math.isfinite(std) and std >= 0):
                raise ValueError(f"height_std: expected a non-negative number, got {std}")
        else:
            std = np.asarray(std, dtype=np.float64)
            if std.shape != h.shape:
                raise ValueError(f"height_std: grid shape {std.shape} differs from {h.shape}")
        h.setflags(write=False)
        object.__setattr__(self, "heights", h)
        object.__setattr__(self, "resolution", res)
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "height_std", std)
        if self.utm_origin is not None:
            utm = tuple(float(v) for v in self.utm_origin)
            if len(utm) != 2:
                raise ValueError(f"utm_origin: expected (easting, northing), got {utm}")
            object.__setattr__(self, "utm_origin", utm)
        object.__setattr__(self, "_range", (float(np.nanmin(h)), float(np.nanmax(h))))

    # ------------------------------------------------------------------ geometry of the grid
    @property
    def shape(self) -> tuple[int, int]:
        return self.heights.shape  # type: ignore[return-value]

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(e_min, e_max, n_min, n_max)`` of the grid nodes, local ENU m."""
        ny, nx = self.shape
        e0, n0 = self.origin
        return e0, e0 + (nx - 1) * self.resolution, n0, n0 + (ny - 1) * self.resolution

    @property
    def height_range(self) -> tuple[float, float]:
        """``(min, max)`` finite height of the grid."""
        return self._range

    def contains(self, e: np.ndarray | float, n: np.ndarray | float) -> np.ndarray:
        """True where ``(e, n)`` lies inside the grid (bilinear height defined)."""
        e_min, e_max, n_min, n_max = self.extent
        e_a, n_a = np.asarray(e, dtype=np.float64), np.asarray(n, dtype=np.float64)
        tol = 1e-9 * self.resolution
        return (
            (e_a >= e_min - tol)
            & (e_a <= e_max + tol)
            & (n_a >= n_min - tol)
            & (n_a <= n_max + tol)
        )

    def _bilinear(
        self, grid: np.ndarray, e: np.ndarray, n: np.ndarray, checked: bool = True
    ) -> np.ndarray:
        ny, nx = grid.shape
        fx = (np.asarray(e, dtype=np.float64) - self.origin[0]) * (1.0 / self.resolution)
        fy = (np.asarray(n, dtype=np.float64) - self.origin[1]) * (1.0 / self.resolution)
        if checked:
            inside = (fx >= -1e-9) & (fx <= nx - 1 + 1e-9) & (fy >= -1e-9) & (fy <= ny - 1 + 1e-9)
        # fmin/fmax map NaN to the bound, so indices stay valid (the result is masked anyway)
        fx = np.fmax(np.fmin(fx, nx - 1.0), 0.0)
        fy = np.fmax(np.fmin(fy, ny - 1.0), 0.0)
        j = np.minimum(fx.astype(np.intp), nx - 2)
        i = np.minimum(fy.astype(np.intp), ny - 2)
        wx, wy = fx - j, fy - i
        flat = grid.ravel()
        k = i * nx + j
        h0 = flat[k]
        h0 += wx * (flat[k + 1] - h0)
        h1 = flat[k + nx]
        h1 += wx * (flat[k + nx + 1] - h1)
        h = h0 + wy * (h1 - h0)
        return np.where(inside, h, np.nan) if checked else h

    def height(self, e: np.ndarray | float, n: np.ndarray | float) -> np.ndarray:
        """Bilinear terrain height at ``(e, n)`` (broadcast); NaN outside the grid."""
        return self._bilinear(self.heights, e, n)

    def height_std_at(self, e: np.ndarray | float, n: np.ndarray | float) -> np.ndarray:
        """1-σ height error at ``(e, n)`` (the scalar, or the bilinear std grid)."""
        if np.ndim(self.height_std) == 0:
            shape = np.broadcast(np.asarray(e), np.asarray(n)).shape
            return np.full(shape, float(self.height_std))
        return self._bilinear(np.asarray(self.height_std), e, n)

    def to_utm(self, e: np.ndarray | float, n: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Local ENU → UTM (easting, northing); needs ``utm_origin``."""
        if self.utm_origin is None:
            raise ValueError("utm_origin: this DEM has no UTM origin")
        return np.asarray(e) + self.utm_origin[0], np.asarray(n) + self.utm_origin[1]


# ------------------------------------------------------------------------------ construction


def hilly_dem(
    size: float = 1000.0,
    resolution: float = 5.0,
    *,
    amplitude: float = 40.0,
    n_hills: int = 12,
    seed: int | np.random.Generator = 0,
    height_std: float = 0.5,
    base: float = 0.0,
) -> DEM:
    """A synthetic hilly terrain: Gaussian hills on a ``size``-metre square centred at (0, 0).

    For tests, benchmarks and the simulator (deterministic for a given ``seed``).
    """
    rng = np.random.default_rng(seed)
    n = int(round(size / resolution)) + 1
    coords = -size / 2 + resolution * np.arange(n)
    E, N = np.meshgrid(coords, coords)
    h = np.full(E.shape, float(base))
    centres = rng.uniform(-size / 2, size / 2, (n_hills, 2))
    widths = rng.uniform(size / 20, size / 5, n_hills)
    peaks = rng.uniform(0.2, 1.0, n_hills) * amplitude
    for (ce, cn), w, p in zip(centres, widths, peaks, strict=True):  # loop over hills, not cells
        h += p * np.exp(-((E - ce) ** 2 + (N - cn) ** 2) / (2 * w * w))
    return DEM(h, (coords[0], coords[0]), resolution, height_std)


def _read_asc(path: Path) -> tuple[dict[str, float], np.ndarray]:
    header: dict[str, float] = {}
    with path.open("r", encoding="ascii") as fh:
        offset = 0
        while True:
            pos = fh.tell()
            line = fh.readline()
            if not line:
                break
            parts = line.split()
            if len(parts) == 2 and parts[0][0].isalpha():
                header[parts[0].lower()] = float(parts[1])
                offset += 1
                continue
            fh.seek(pos)
            break
        data = np.loadtxt(fh, dtype=np.float64, ndmin=2)
    for key in ("ncols", "nrows", "cellsize"):
        if key not in header:
            raise ValueError(f"{path}: ESRI ASCII grid header lacks {key!r}")
    if data.shape != (int(header["nrows"]), int(header["ncols"])):
        raise ValueError(
            f"{path}: grid is {data.shape}, header says {int(header['nrows'])}×"
            f"{int(header['ncols'])}"
        )
    return header, data


def load_dem(
    path: str | Path,
    *,
    utm_origin: tuple[float, float] | None = None,
    utm_zone: str | None = None,
    height_std: float | None = None,
) -> DEM:
    """Load a DEM from ``.npz`` (local ENU) or an ESRI ASCII grid ``.asc`` (UTM coordinates).

    ``.npz`` keys: ``heights`` (row 0 south), ``origin`` (E, N of ``heights[0, 0]``, local
    ENU m), ``resolution``, and optionally ``height_std``, ``utm_origin``, ``utm_zone``.

    ``.asc``: the ESRI header (``ncols nrows xllcorner|xllcenter yllcorner|yllcenter cellsize
    [nodata_value]``), rows from north to south, coordinates in UTM. The local origin is the
    mission's ``utm_origin`` when given; otherwise the centre of the grid's south-west cell.
    ``NODATA`` cells become NaN (rays pass through them as if there were no terrain).

    Keyword arguments override what the file says.
    """
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"DEM file not found: {p}")
    suffix = p.suffix.lower()
    if suffix == ".npz":
        with np.load(p, allow_pickle=False) as z:
            if "heights" not in z:
                raise ValueError(f"{p}: .npz DEM lacks 'heights'")
            heights = z["heights"]
            origin = tuple(z["origin"]) if "origin" in z else (0.0, 0.0)
            res = float(z["resolution"]) if "resolution" in z else 1.0
            std: float | np.ndarray = 0.0
            if "height_std" in z:
                std = z["height_std"] if z["height_std"].ndim else float(z["height_std"])
            file_utm = tuple(z["utm_origin"]) if "utm_origin" in z else None
            file_zone = str(z["utm_zone"]) if "utm_zone" in z else None
        return DEM(
            heights,
            origin,
            res,
            std if height_std is None else height_std,
            utm_origin if utm_origin is not None else file_utm,
            utm_zone if utm_zone is not None else file_zone,
        )
    if suffix == ".asc":
        header, data = _read_asc(p)
        res = header["cellsize"]
        if "xllcenter" in header:
            e_ll, n_ll = header["xllcenter"], header["yllcenter"]
        elif "xllcorner" in header:
            e_ll, n_ll = header["xllcorner"] + res / 2, header["yllcorner"] + res / 2
        else:
            raise ValueError(f"{p}: ESRI header lacks xllcorner/xllcenter")
        if "nodata_value" in header:
            data = np.where(data == header["nodata_value"], np.nan, data)
        utm = utm_origin if utm_origin is not None else (e_ll, n_ll)
        return DEM(
            data[::-1].copy(),
            (e_ll - utm[0], n_ll - utm[1]),
            res,
            0.0 if height_std is None else height_std,
            utm,
            utm_zone,
        )
    raise ValueError(f"{p}: unknown DEM format {suffix!r} (expected .npz or .asc)")


def save_dem(dem: DEM, path: str | Path) -> None:
    """Write ``dem`` as ``.npz`` or ESRI ``.asc`` (UTM coordinates; needs ``utm_origin``)."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".npz":
        extra: dict[str, np.ndarray] = {}
        if dem.utm_origin is not None:
            extra["utm_origin"] = np.asarray(dem.utm_origin)
        if dem.utm_zone is not None:
            extra["utm_zone"] = np.asarray(dem.utm_zone)
        np.savez(
            p,
            heights=dem.heights,
            origin=np.asarray(dem.origin),
            resolution=np.asarray(dem.resolution),
            height_std=np.asarray(dem.height_std),
            **extra,
        )
        return
    if suffix == ".asc":
        utm = dem.utm_origin or (0.0, 0.0)
        ny, nx = dem.shape
        header = (
            f"ncols {nx}\nnrows {ny}\nxllcenter {dem.origin[0] + utm[0]!r}\n"
            f"yllcenter {dem.origin[1] + utm[1]!r}\ncellsize {dem.resolution!r}\n"
            "NODATA_value -9999"
        )
        data = np.where(np.isfinite(dem.heights), dem.heights, -9999.0)[::-1]
        np.savetxt(p, data, fmt="%.6f", header=header, comments="")
        return
    raise ValueError(f"{p}: unknown DEM format {suffix!r} (expected .npz or .asc)")


# ------------------------------------------------------------------------------ ray casting


def _refine(
    f: Callable[[np.ndarray, np.ndarray], np.ndarray],
    idx: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    tol: float,
    max_iter: int = 60,
) -> np.ndarray:
    """Root of ``f`` in brackets ``[lo, hi]`` (f(lo) > 0 >= f(hi)) by the Illinois method.

    Regula falsi keeps the bracket (robust like bisection) and, along a ray, the bilinear
    surface is piecewise quadratic, so it converges in a handful of iterations where bisection
    needs ~25 to reach a micrometre; the Illinois halving prevents one end from sticking.
    """
    flo, fhi = f(idx, lo), f(idx, hi)
    flo = np.where(np.isnan(flo), 1.0, flo)
    last_below = np.zeros(idx.size, dtype=bool)
    last_above = np.zeros(idx.size, dtype=bool)
    tn = hi
    for _ in range(max_iter):
        denom = flo - fhi
        ok = denom > 0
        tn = lo + flo * (hi - lo) / np.where(ok, denom, 1.0)
        tn = np.where(ok & (tn > lo) & (tn < hi), tn, 0.5 * (lo + hi))
        ft = f(idx, tn)
        below = ft <= 0
        above = ~below
        # Illinois: halve the value of the end kept twice in a row
        flo = np.where(below & last_below, 0.5 * flo, np.where(above, ft, flo))
        fhi = np.where(above & last_above, 0.5 * fhi, np.where(below, ft, fhi))
        hi = np.where(below, tn, hi)
        lo = np.where(above, tn, lo)
        last_below, last_above = below, above
        if np.all((hi - lo < tol) | (np.abs(ft) < 1e-3 * tol)):
            break
    return tn


class RayHits(NamedTuple):
    """Result of :func:`intersect_rays`: ``points`` (N, 3) NaN where ``hit`` is False."""

    points: np.ndarray
    hit: np.ndarray


def _slab(o: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, ...]:
    """Parameter interval ``[t_in, t_out]`` where ``lo <= o + t d <= hi``, over the last axis
    (E, N, U slabs at once), intersected across it."""
    flat = np.abs(d) < 1e-12
    inv = 1.0 / np.where(flat, 1.0, d)
    ta = (lo - o) * inv
    tb = (hi - o) * inv
    inside = (o >= lo) & (o <= hi)
    t_in = np.where(flat, np.where(inside, -np.inf, np.inf), np.minimum(ta, tb))
    t_out = np.where(flat, np.where(inside, np.inf, -np.inf), np.maximum(ta, tb))
    return t_in.max(axis=-1), t_out.min(axis=-1)


def intersect_rays(
    dem: DEM,
    origins: np.ndarray,
    directions: np.ndarray,
    max_range: float = 5000.0,
    *,
    height_offset: np.ndarray | float = 0.0,
    step: float | None = None,
    tol: float = 1e-5,
    block: int = 64,
) -> RayHits:
    """First intersection of rays with the terrain (eq. 1's ``f``: march, then refine).

    Each ray is first clipped to the box that can contain terrain (the grid's extent and its
    height range), then marched in steps of ``step`` metres of *horizontal* travel (default half
    a cell, so no ridge of the bilinear surface is stepped over at the sampling resolution) until
    it goes from above to below the surface; the bracket is refined (Illinois regula falsi, a
    bracketing method like bisection) to ``tol`` metres along the ray. Everything is vectorized
    over rays; the only Python loops are over blocks of ``block`` march steps and over
    refinement iterations.

    Parameters
    ----------
    origins, directions
        (N, 3) ENU; directions need not be unit (they are normalized).
    max_range
        metres along the ray beyond which a hit is not sought.
    height_offset
        (N,) or scalar, added to the terrain for each ray (the DEM height-error
        sigma points of the Unscented Transform).

    Returns
    -------
    RayHits(points (N, 3), hit (N,)): rays that leave the map, point upwards past every hill,
    start below the terrain or exceed ``max_range`` get ``hit = False`` and NaN points.
    """
    O = np.asarray(origins, dtype=np.float64)
    D = np.asarray(directions, dtype=np.float64)
    if O.ndim != 2 or O.shape[1] != 3:
        raise ValueError(f"origins: expected (N, 3), got {O.shape}")
    if D.shape != O.shape:
        raise ValueError(f"directions: expected {O.shape} like origins, got {D.shape}")
    if not (np.all(np.isfinite(O)) and np.all(np.isfinite(D))):
        raise ValueError("origins/directions: contain NaN or infinity")
    norm = np.linalg.norm(D, axis=1)
    if np.any(norm == 0):
        raise ValueError("directions: zero-length direction")
    D = D / norm[:, None]
    n_rays = O.shape[0]
    off = np.broadcast_to(np.asarray(height_offset, dtype=np.float64), (n_rays,))
    if not np.all(np.isfinite(off)):
        raise ValueError("height_offset: contains NaN or infinity")
    if not (max_range > 0):
        raise ValueError(f"max_range: expected positive metres, got {max_range}")
    res = dem.resolution
    step = 0.5 * res if step is None else float(step)

    e_min, e_max, n_min, n_max = dem.extent
    h_lo, h_hi = dem.height_range
    lo = np.column_stack([np.full(n_rays, e_min), np.full(n_rays, n_min), h_lo + off])
    hi = np.column_stack([np.full(n_rays, e_max), np.full(n_rays, n_max), h_hi + off])
    t_in, t_out = _slab(O, D, lo, hi)
    # Only the part of the ray inside the box that can hold terrain is searched; above the
    # highest hill is always "above the terrain", so only a start below the surface fails.
    t0 = np.maximum(t_in, 0.0)
    t1 = np.minimum(t_out, float(max_range))

    cache: dict[str, object] = {"idx": None}

    def f(idx: np.ndarray, t: np.ndarray) -> np.ndarray:
        # height of the ray above the terrain (samples lie inside the clipped box, so the
        # unchecked bilinear is safe); the rays' components are gathered once per subset
        if cache["idx"] is not idx:
            cache.update(idx=idx, o=O[idx].T.copy(), d=D[idx].T.copy(), off=off[idx])
        o, d, offs = cache["o"], cache["d"], cache["off"]
        if t.ndim == 2:
            o, d, offs = o[..., None], d[..., None], offs[:, None]
        e, n, z = o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]
        return z - dem._bilinear(dem.heights, e, n, False) - offs

    hit = np.zeros(n_rays, dtype=bool)
    ta = np.zeros(n_rays)
    tb = np.zeros(n_rays)
    idx = np.flatnonzero(t1 >= t0)
    if idx.size:
        horiz = np.hypot(D[idx, 0], D[idx, 1])
        seg = t1[idx] - t0[idx]
        # steps of `step` metres of horizontal travel; a vertical ray needs one step
        dt = np.minimum(step / np.maximum(horiz, 1e-300), seg)
        dt = np.maximum(dt, 1e-9)
        n_steps = np.ceil(seg / dt).astype(np.int64)
        # the first block includes t0 itself (a ray starting below the terrain is a miss)
        width = int(min(block, n_steps.max() + 1))
        k = 0
        prev_t = t0[idx]
        while idx.size:
            ks = np.arange(k, k + width)
            t = np.minimum(t0[idx, None] + dt[:, None] * ks[None, :], t1[idx, None])
            fv = f(idx, t)
            below = fv <= 0
            found = below.any(axis=1)
            first = np.argmax(below, axis=1)
            if k == 0:
                # on the surface at t0 (flat terrain entered through the box top) is a hit
                start_below = found & (first == 0) & (fv[:, 0] < -tol)
                found &= ~start_below
            else:
                start_below = np.zeros_like(found)
            if found.any():
                rows = np.flatnonzero(found)
                j = first[rows]
                prev = np.where(j > 0, t[rows, np.maximum(j - 1, 0)], prev_t[rows])
                ta[idx[rows]] = prev
                tb[idx[rows]] = t[rows, j]
                hit[idx[rows]] = True
            keep = ~found & ~start_below & (n_steps >= k + width)
            prev_t = t[keep, -1]
            idx, dt, n_steps = idx[keep], dt[keep], n_steps[keep]
            k += width
            width = block
    hidx = np.flatnonzero(hit)
    if hidx.size:
        tb[hidx] = _refine(f, hidx, ta[hidx], tb[hidx], tol)
    points = np.full((n_rays, 3), np.nan)
    points[hit] = O[hit] + tb[hit, None] * D[hit]
    return RayHits(points, hit)
