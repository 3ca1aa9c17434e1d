"""A scenario's terrain as rasters: heights (the DEM), land cover, texture, shade, distractors.

All rasters share one layout: row ``i`` is northing ``n0 + i·res``, column ``j`` is easting
``e0 + j·res``, the value sits at the cell *centre* (so ``cv2.remap`` pixel coordinates are
``((e - e0)/res, (n - n0)/res)``). The height raster becomes the mission's
:class:`comets_core.dem.DEM`; the others feed the renderer's per-pixel
:class:`uav_sim.appearance.SceneLayers` maps.

Generated relief (seeded, deterministic): a Gaussian random field with a power-law spectrum
rolled off below ``relief_scale``, scaled to ``relief_std`` m, plus a plane, with the apron
levelled, shifted so the first fire's base is at ``base_height``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from comets_core.dem import DEM
from uav_sim.scenario import COVER_CODES, Scenario

DISTRACTOR_VISUAL = 1
DISTRACTOR_IR = 2


@dataclass(frozen=True)
class Raster:
    """A georeferenced raster: ``data[i, j]`` at ``(e0 + j·res, n0 + i·res)`` (cell centres)."""

    data: np.ndarray
    e0: float
    n0: float
    res: float

    @property
    def shape(self) -> tuple[int, int]:
        return self.data.shape[:2]

    def pixel(self, e: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fractional ``(col, row)`` of ENU points, as ``cv2.remap`` wants them."""
        return (e - self.e0) / self.res, (n - self.n0) / self.res

    def grid(self) -> tuple[np.ndarray, np.ndarray]:
        """Easting and northing of every cell centre, each ``shape``."""
        h, w = self.shape
        return np.meshgrid(self.e0 + self.res * np.arange(w), self.n0 + self.res * np.arange(h))

    def sample(self, e: np.ndarray, n: np.ndarray, *, nearest: bool = False) -> np.ndarray:
        """Bilinear (or nearest) values at points; outside the raster: edge value."""
        x, y = self.pixel(np.asarray(e, np.float64), np.asarray(n, np.float64))
        interp = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
        out = remap_points(self.data, x, y, interp, cv2.BORDER_REPLICATE)
        return out.reshape(np.shape(x) + self.data.shape[2:])


def remap_points(
    img: np.ndarray, x: np.ndarray, y: np.ndarray, interp: int, border: int, value: float = 0.0
) -> np.ndarray:
    """``cv2.remap`` at scattered points (any shape), flattened to ``(size,) + channels``.

    cv2.remap wants maps narrower than 32767 columns, so long vectors are folded into rows.
    """
    xf = np.ravel(x).astype(np.float32)
    yf = np.ravel(y).astype(np.float32)
    size = xf.size
    if size == 0:
        return np.zeros((0,) + img.shape[2:], img.dtype)
    width = min(size, 1024)
    rows = -(-size // width)
    pad = rows * width - size
    if pad:
        xf = np.concatenate([xf, np.zeros(pad, np.float32)])
        yf = np.concatenate([yf, np.zeros(pad, np.float32)])
    out = cv2.remap(
        img,
        xf.reshape(rows, width),
        yf.reshape(rows, width),
        interp,
        borderMode=border,
        borderValue=value,
    )
    return out.reshape((rows * width,) + img.shape[2:])[:size]


@dataclass(frozen=True)
class TerrainRasters:
    heights: Raster  # float32 m
    cover: Raster  # uint8 COVER_CODES, finer resolution
    texture: Raster  # uint8 (0..255 for 0..1), repeated periodic tile, own grid
    distractor: Raster  # uint8 bit mask: 1 visual, 2 IR, same grid as cover
    shade: Raster  # float32 illumination factor, same grid as heights
    height_std: float


def _fractal(
    shape: tuple[int, int], res: float, scale: float, rng: np.random.Generator
) -> np.ndarray:
    """Zero-mean, unit-std Gaussian random field, ``k^-3`` spectrum rolled off at ``1/scale``."""
    h, w = shape
    ky = np.fft.fftfreq(h, d=res)[:, None]
    kx = np.fft.rfftfreq(w, d=res)[None, :]
    k = np.hypot(kx, ky)
    k0 = 1.0 / scale
    amp = (k0**2 + k**2) ** -1.5  # flat below k0, k^-3 above: smooth hills, rough detail
    amp[0, 0] = 0.0
    noise = rng.standard_normal((h, w))
    field = np.fft.irfft2(np.fft.rfft2(noise) * amp, s=(h, w))
    return field / max(float(field.std()), 1e-12)


def _polygon_mask(raster: Raster, polygon: np.ndarray) -> np.ndarray:
    mask = np.zeros(raster.shape, np.uint8)
    x, y = raster.pixel(polygon[:, 0], polygon[:, 1])
    pts = np.round(np.stack([x, y], axis=1) * 16).astype(np.int32)  # 4 fractional bits
    cv2.fillPoly(mask, [pts], 1, lineType=cv2.LINE_8, shift=4)
    return mask.astype(bool)


def _disc_mask(raster: Raster, centre: np.ndarray, radius: float) -> np.ndarray:
    mask = np.zeros(raster.shape, np.uint8)
    x, y = raster.pixel(centre[0], centre[1])
    r = max(int(round(radius / raster.res * 16)), 1)
    cv2.circle(mask, (int(round(x * 16)), int(round(y * 16))), r, 1, -1, cv2.LINE_8, shift=4)
    return mask.astype(bool)


def build_terrain(
    scenario: Scenario,
    *,
    cover_res: float = 0.5,
    texture_res: float = 0.25,
    texture_tile: int = 1024,
) -> TerrainRasters:
    """Rasterize a scenario's terrain (deterministic in ``scenario.seed``).

    The height grid spans the area plus ``terrain.margin`` at ``terrain.resolution``; cover and
    distractors at ``cover_res`` over the same extent. The texture is a periodic tile of
    ``texture_tile``² cells at ``texture_res`` (0.25 m keeps it sharp down to ~20 m range with a
    320×240 camera), repeated over the extent and quantized to ``uint8`` (texture 0..255 ↔ 0..1)
    so the renderer samples it with one cheap ``cv2.remap``.
    """
    t, a = scenario.terrain, scenario.area
    rng = np.random.default_rng([scenario.seed, 0x7E44A1])
    m = t.margin
    e0, n0 = a.e_min - m, a.n_min - m
    if t.dem_file is not None:
        heights = _heights_from_file(t.dem_file)
    else:
        w = int(np.ceil((a.e_max - a.e_min + 2 * m) / t.resolution)) + 1
        h = int(np.ceil((a.n_max - a.n_min + 2 * m) / t.resolution)) + 1
        hr = Raster(np.zeros((h, w), np.float32), e0, n0, t.resolution)
        e, n = hr.grid()
        z = t.relief_std * _fractal((h, w), t.resolution, t.relief_scale, rng)
        z += t.slope[0] * e + t.slope[1] * n
        for poly in scenario.cover:
            if poly.kind in t.flatten:
                inside = _polygon_mask(hr, poly.polygon)
                if inside.any():
                    # Level the polygon and blend the rim over ~10 m so it reads as graded.
                    level = float(np.mean(z[inside]))
                    dist = cv2.distanceTransform((~inside).astype(np.uint8), cv2.DIST_L2, 5)
                    wgt = np.clip(1.0 - dist * t.resolution / 10.0, 0.0, 1.0)
                    z = wgt * level + (1.0 - wgt) * z
        heights = Raster(z.astype(np.float32), e0, n0, t.resolution)
        if scenario.fires:
            ref = scenario.fires[0].position
            z0 = float(heights.sample(np.array([ref[0]]), np.array([ref[1]]))[0])
        else:
            z0 = float(np.mean(z))
        heights = Raster((z - z0 + t.base_height).astype(np.float32), e0, n0, t.resolution)

    # Cover, texture and distractors at a finer resolution over the same extent.
    ch = int(round((heights.shape[0] - 1) * heights.res / cover_res)) + 1
    cw = int(round((heights.shape[1] - 1) * heights.res / cover_res)) + 1
    cov = Raster(np.zeros((ch, cw), np.uint8), heights.e0, heights.n0, cover_res)
    cover = cov.data
    for poly in scenario.cover:
        cover[_polygon_mask(cov, poly.polygon)] = COVER_CODES[poly.kind]
    distractor = np.zeros((ch, cw), np.uint8)
    for d in scenario.distractors:
        bits = (DISTRACTOR_VISUAL if "visual" in d.sensors else 0) | (
            DISTRACTOR_IR if "ir" in d.sensors else 0
        )
        if not bits:
            continue
        mask = (
            _polygon_mask(cov, d.polygon)
            if d.polygon is not None
            else _disc_mask(cov, d.position, d.radius)
        )
        distractor[mask] |= bits
    # Texture: two octaves of the same field family (metre-scale patches, 0.5 m grain); the
    # FFT synthesis makes the tile periodic, so wrapping leaves no seams.
    tt = (texture_tile, texture_tile)
    tex = 0.65 * _fractal(tt, texture_res, 4.0, rng) + 0.35 * _fractal(tt, texture_res, 0.6, rng)
    tex = np.clip(127.5 + 46.0 * tex, 0.0, 255.0).astype(np.uint8)
    th = int(round((heights.shape[0] - 1) * heights.res / texture_res)) + 1
    tw = int(round((heights.shape[1] - 1) * heights.res / texture_res)) + 1
    tex = np.tile(tex, (th // texture_tile + 1, tw // texture_tile + 1))[:th, :tw]

    return TerrainRasters(
        heights=heights,
        cover=Raster(cover, cov.e0, cov.n0, cover_res),
        texture=Raster(np.ascontiguousarray(tex), heights.e0, heights.n0, texture_res),
        distractor=Raster(distractor, cov.e0, cov.n0, cover_res),
        shade=Raster(
            hillshade(heights, scenario.sun_direction), heights.e0, heights.n0, heights.res
        ),
        height_std=t.height_std,
    )


def hillshade(heights: Raster, sun: np.ndarray, ambient: float = 0.55) -> np.ndarray:
    """Illumination factor ``ambient + (1-ambient)·max(0, n·s)/s_z`` in about [0.5, 1.2].

    Normalized by the sun's elevation so flat ground reads 1.0 whatever the hour.
    """
    gy, gx = np.gradient(heights.data.astype(np.float64), heights.res)
    normal = np.stack([-gx, -gy, np.ones_like(gx)], axis=-1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    lit = np.maximum(normal @ sun, 0.0) / max(sun[2], 1e-3)
    return np.clip(ambient + (1.0 - ambient) * lit, 0.3, 1.25).astype(np.float32)


def _heights_from_file(path: str) -> Raster:
    from comets_core.dem import load_dem

    return dem_to_raster(load_dem(path))


def dem_to_raster(dem: DEM) -> Raster:
    """The height raster of a :class:`comets_core.dem.DEM` (same node-registered layout)."""
    h = np.asarray(dem.heights, np.float64)
    if not np.all(np.isfinite(h)):
        # Voids would poison the renderer's interpolation: fill them with the nearest height.
        bad = ~np.isfinite(h)
        idx = cv2.distanceTransformWithLabels(
            bad.astype(np.uint8), cv2.DIST_L2, 5, labelType=cv2.DIST_LABEL_PIXEL
        )[1]
        good_vals = h[~bad]
        lab_of_good = idx[~bad]
        lut = np.zeros(idx.max() + 1)
        lut[lab_of_good] = good_vals
        h = np.where(bad, lut[idx], h)
    return Raster(h.astype(np.float32), float(dem.origin[0]), float(dem.origin[1]), dem.resolution)


def scenario_dem(scenario: Scenario, terrain: TerrainRasters) -> DEM:
    """The mission's :class:`comets_core.dem.DEM` (with UTM origin/zone and height error)."""
    a = scenario.area
    hr = terrain.heights
    return DEM(
        heights=hr.data.astype(np.float64),
        origin=(hr.e0, hr.n0),
        resolution=hr.res,
        height_std=terrain.height_std,
        utm_origin=(a.origin_e, a.origin_n),
        utm_zone=f"{a.utm_zone}{'N' if a.utm_north else 'S'}",
    )
