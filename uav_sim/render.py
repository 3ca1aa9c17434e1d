"""Camera renderer: casts every pixel's ray onto the DEM and fills the scene layers (docs/sim.md).

Geometry uses the project's frame conventions (:mod:`comets_core.frames`: the camera pose
``(R_world_cam, C_world)`` and the OpenCV pinhole + distortion model) but has its *own* ray code
path, so that tests can cross-check it against ``cv2.projectPoints`` independently of AIIP's
geolocation (which uses :func:`comets_core.dem.intersect_rays`).

Ray casting, per frame, at 320×240 in a few milliseconds:

1. **Coarse stage**: one ray every ``coarse`` pixels (and along the last row/column) is marched
   with a *conservative* step (the ray's height above the terrain divided by the fastest rate at
   which ray and terrain can close given the DEM's maximum slope: sphere tracing on a height
   field), then refined by regula falsi in the last bracket. Grazing rays that need too many
   steps are marked unresolved.
2. **Fine stage**: the coarse ray lengths are interpolated to every pixel (``cv2.remap``) and two
   Newton iterations solve ``o_z + t d_z = h(o_xy + t d_xy)``, looking up height and gradient in
   one 3-channel ``cv2.remap`` of a precomputed ``[h, ∂h/∂x, ∂h/∂y]`` image.
3. **Fallback**: pixels whose Newton residual stays above ``tol`` (silhouettes of hills, sky
   boundaries, grazing rays) are marched individually with the coarse-stage code.

The ground point of each pixel then indexes the terrain rasters (cover, distractors: nearest;
texture on a periodic tile and shading: bilinear). Fires are drawn in two parts: the burning
base disc on the ground and the flames, a cone of ``flame_height`` above the base whose height
flickers per frame, intersected analytically with the rays of the fire's image window (flames
occlude the terrain behind them and are hidden by terrain in front). The layers then go through
the appearance model (:mod:`uav_sim.appearance`) and the channel's JPEG.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from comets_core.messages import CameraInfo
from uav_sim.appearance import COVER_SKY, SceneLayers, render_ir, render_visual
from uav_sim.scenario import Fire
from uav_sim.terrain import TerrainRasters, remap_points


@dataclass(frozen=True)
class FireGeom:
    """A fire placed on the terrain: base centre ``(e, n, z)`` and its sizes."""

    centre: np.ndarray
    radius: float
    flame_height: float
    flicker: float
    start: float


@dataclass(frozen=True)
class Rendered:
    """One rendered frame: the image (RGB or grey uint8) and its scene layers."""

    image: np.ndarray
    layers: SceneLayers

    @property
    def fire_mask(self) -> np.ndarray:
        return self.layers.fire_mask


def camera_rays(camera: CameraInfo) -> np.ndarray:
    """Unit rays of every pixel centre in the camera optical frame, (H, W, 3) float64.

    Undistortion by ``cv2.undistortPoints`` with a convergence criterion (an independent path
    from :func:`comets_core.frames.undistort_normalized`), iterated to sub-micro-pixel error.
    """
    w, h = camera.width, camera.height
    uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    pts = np.stack([uu.ravel(), vv.ravel()], axis=1)[:, None, :]
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-9)
    xy = cv2.undistortPoints(
        pts,
        np.asarray(camera.K, np.float64),
        np.asarray(camera.dist, np.float64),
        R=None,
        P=None,
        criteria=crit,
    ).reshape(h, w, 2)
    rays = np.concatenate([xy, np.ones((h, w, 1))], axis=2)
    return rays / np.linalg.norm(rays, axis=2, keepdims=True)


class TerrainCaster:
    """Ray casting on a height raster (the renderer's own path; module docstring, stages 1, 3)."""

    def __init__(self, terrain: TerrainRasters, *, tol: float = 0.02, max_range: float = 3000.0):
        hr = terrain.heights
        self.e0, self.n0, self.res = hr.e0, hr.n0, hr.res
        z = hr.data.astype(np.float32)
        self.h_img = z
        gy, gx = np.gradient(z.astype(np.float64))  # per cell: dh/drow, dh/dcol
        self.hg_img = np.ascontiguousarray(np.dstack([z, gx, gy]).astype(np.float32))
        self.rows, self.cols = z.shape
        self.z_min, self.z_max = float(z.min()), float(z.max())
        # Bilinear surfaces are no steeper than the steepest cell edge: the conservative slope.
        sx = np.abs(np.diff(z, axis=1)).max() if self.cols > 1 else 0.0
        sy = np.abs(np.diff(z, axis=0)).max() if self.rows > 1 else 0.0
        self.max_slope = float(max(sx, sy)) / self.res * math.sqrt(2.0) + 1e-3
        self.tol = tol
        self.max_range = max_range
        self.refine_iter = 6  # marched fallback pixels get no Newton step after it

    def height(self, e: np.ndarray, n: np.ndarray) -> np.ndarray:
        """Bilinear height (NaN outside the raster)."""
        x = (np.asarray(e, np.float64) - self.e0) / self.res
        y = (np.asarray(n, np.float64) - self.n0) / self.res
        out = remap_points(self.h_img, x, y, cv2.INTER_LINEAR, cv2.BORDER_CONSTANT, np.nan)
        inside = (x >= 0) & (x <= self.cols - 1) & (y >= 0) & (y <= self.rows - 1)
        return np.where(inside, out.reshape(np.shape(x)), np.nan)

    def _box(self, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ray interval inside the raster's footprint and height range."""
        lo = np.array([self.e0, self.n0, self.z_min - 1.0])
        hi = np.array(
            [
                self.e0 + (self.cols - 1) * self.res,
                self.n0 + (self.rows - 1) * self.res,
                self.z_max + 1.0,
            ]
        )
        with np.errstate(divide="ignore", invalid="ignore"):
            ta = (lo - o) / d
            tb = (hi - o) / d
        flat = np.abs(d) < 1e-12
        inside = (o >= lo) & (o <= hi)
        t_in = np.where(flat, np.where(inside, -np.inf, np.inf), np.minimum(ta, tb)).max(axis=-1)
        t_out = np.where(flat, np.where(inside, np.inf, -np.inf), np.maximum(ta, tb)).min(axis=-1)
        return np.maximum(t_in, 0.0), np.minimum(t_out, self.max_range)

    def march(
        self, o: np.ndarray, d: np.ndarray, samples: int = 64, refine: int | None = None
    ) -> np.ndarray:
        """Ray length ``t`` to the first terrain hit for rays ``o + t d`` (N, 3); NaN if none.

        All rays are sampled at once at ``samples`` points spread over their part inside the
        terrain's bounding box (denser near the start, where ridges in front matter most), the
        first sample below the surface brackets the hit and regula falsi refines it. One
        ``cv2.remap`` serves all samples, so the cost is nearly independent of the ray count.
        """
        n = o.shape[0]
        if n > 4096:  # bound the (rays × samples) temporaries
            return np.concatenate(
                [
                    self.march(o[i : i + 4096], d[i : i + 4096], samples, refine)
                    for i in range(0, n, 4096)
                ]
            )
        t_out = np.full(n, np.nan)
        if n == 0:
            return t_out
        t0, t1 = self._box(o, d)
        ok = t1 > t0
        if not ok.any():
            return t_out
        idx = np.nonzero(ok)[0]
        o_, d_, a, b = o[idx], d[idx], t0[idx], t1[idx]
        # Quadratic spacing: fine near the box entry, coarser far away where the projected
        # size of a missed bump is small.
        s = (np.linspace(0.0, 1.0, samples) ** 1.5).astype(np.float32)
        tt = a.astype(np.float32)[:, None] + (b - a).astype(np.float32)[:, None] * s[None, :]
        inv = 1.0 / self.res
        px = tt * np.float32(inv) * d_[:, 0:1].astype(np.float32)
        px += ((o_[:, 0:1] - self.e0) * inv).astype(np.float32)
        py = tt * np.float32(inv) * d_[:, 1:2].astype(np.float32)
        py += ((o_[:, 1:2] - self.n0) * inv).astype(np.float32)
        hz = cv2.remap(
            self.h_img, px, py, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan
        )
        clear = tt * d_[:, 2:3].astype(np.float32)
        clear += o_[:, 2:3].astype(np.float32)
        clear -= hz
        under = clear <= self.tol  # NaN (off the raster) is never under
        first = np.argmax(under, axis=1)
        hit = under[np.arange(idx.size), first]
        if not hit.any():
            return t_out
        rows = np.nonzero(hit)[0]
        k = first[rows]
        hi = tt[rows, k]
        lo = np.where(k > 0, tt[rows, np.maximum(k - 1, 0)], tt[rows, 0])
        t_out[idx[rows]] = self._refine(o_[rows], d_[rows], lo, hi, refine or self.refine_iter)
        return t_out

    def _refine(
        self, o: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray, iterations: int
    ) -> np.ndarray:
        def f(t: np.ndarray) -> np.ndarray:
            p = o + t[:, None] * d
            return p[:, 2] - self.height(p[:, 0], p[:, 1])

        flo, fhi = f(lo), f(hi)
        flo = np.where(np.isnan(flo), 1.0, flo)
        fhi = np.where(np.isnan(fhi), -1.0, fhi)
        t = hi.copy()
        for _ in range(iterations):
            denom = flo - fhi
            tn = np.where(
                denom > 1e-12, hi - fhi * (hi - lo) / np.where(denom > 1e-12, denom, 1.0), hi
            )
            tn = np.where((tn >= lo) & (tn <= hi), tn, 0.5 * (lo + hi))
            ft = f(tn)
            ft = np.where(np.isnan(ft), -1.0, ft)
            below = ft <= 0
            hi, fhi = np.where(below, tn, hi), np.where(below, ft, fhi)
            lo, flo = np.where(below, lo, tn), np.where(below, flo, ft)
            t = tn
            if np.all(np.abs(ft) < 1e-2):
                break
        return t


@dataclass(frozen=True)
class _TerrainImages:
    caster: TerrainCaster
    dem4: np.ndarray
    cd4: np.ndarray


_SHARED: dict[int, _TerrainImages] = {}


def _terrain_images(terrain: TerrainRasters) -> _TerrainImages:
    """The per-terrain lookup images, built once and shared by every camera's renderer.

    4-channel images: cv2.remap is as fast on 4 channels as on 1 (SIMD), and much faster than
    on 2 or 3, so height, its gradient and the shading travel together, and so do cover and
    distractor codes (nearest) on the cover grid. ~35 MB for lousa: shared, not per camera.
    """
    key = id(terrain)
    got = _SHARED.get(key)
    if got is not None:
        return got
    hr, sh = terrain.heights, terrain.shade
    if (hr.shape, hr.e0, hr.n0, hr.res) != (sh.shape, sh.e0, sh.n0, sh.res):
        raise ValueError("terrain: shade raster must share the height grid")
    caster = TerrainCaster(terrain)
    dem4 = np.ascontiguousarray(np.dstack([caster.hg_img, sh.data]).astype(np.float32))
    cov = terrain.cover
    zero = np.zeros_like(cov.data)
    cd4 = np.ascontiguousarray(np.dstack([cov.data, terrain.distractor.data, zero, zero]))
    got = _TerrainImages(caster, dem4, cd4)
    _SHARED[key] = got
    weakref.finalize(terrain, _SHARED.pop, key, None)  # dropped with the terrain
    return got


class Renderer:
    """Renders one camera of a vehicle over a scenario's terrain and fires.

    Parameters
    ----------
    terrain
        the scenario's rasters (:func:`uav_sim.terrain.build_terrain`).
    fires
        fires placed on the terrain (:func:`place_fires`).
    camera
        intrinsics; ``camera.kind`` selects visual (``visual``/``photo``) or ``ir``.
    coarse
        pixel spacing of the coarse ray grid.
    newton
        Newton iterations of the fine stage.
    tol
        metres of height residual above which a pixel is marched individually.
    """

    def __init__(
        self,
        terrain: TerrainRasters,
        fires: tuple[FireGeom, ...],
        camera: CameraInfo,
        *,
        coarse: int = 16,
        newton: int = 1,
        tol: float = 0.05,
    ) -> None:
        if coarse < 2:
            raise ValueError("coarse: expected a spacing of at least 2 pixels")
        if newton < 1:
            raise ValueError("newton: expected at least one iteration")
        self.terrain = terrain
        self.fires = tuple(fires)
        self.camera = camera
        shared = _terrain_images(terrain)
        self.caster = shared.caster
        self.newton = newton
        self.tol = tol
        self.last_fallback = 0
        h, w = camera.height, camera.width
        self.rays_cam = camera_rays(camera)
        self._ray_planes = [
            np.ascontiguousarray(self.rays_cam[..., k].astype(np.float32)) for k in range(3)
        ]
        # Coarse grid, always including the last row and column so interpolation never
        # extrapolates; and the remap maps that spread it back to every pixel.
        cu = np.unique(np.r_[np.arange(0, w, coarse), w - 1])
        cv = np.unique(np.r_[np.arange(0, h, coarse), h - 1])
        self._cu, self._cv = cu, cv
        self._coarse_rays = self.rays_cam[np.ix_(cv, cu)].reshape(-1, 3)
        mx = np.interp(np.arange(w), cu, np.arange(cu.size)).astype(np.float32)
        my = np.interp(np.arange(h), cv, np.arange(cv.size)).astype(np.float32)
        up_x, up_y = np.meshgrid(mx, my)
        self._up_x, self._up_y = up_x.astype(np.float32), up_y.astype(np.float32)
        self._dem4, self._cd4 = shared.dem4, shared.cd4
        self._zero = np.zeros((h, w), np.float32)

    def _directions(self, R: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rx, ry, rz = self._ray_planes
        out = []
        for k in range(3):
            p = cv2.addWeighted(rx, float(R[k, 0]), ry, float(R[k, 1]), 0.0)
            out.append(cv2.scaleAdd(rz, float(R[k, 2]), p))
        return out[0], out[1], out[2]

    # ------------------------------------------------------------------ geometry

    def cast(
        self, R_world_cam: np.ndarray, C_world: np.ndarray
    ) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray], np.ndarray]:
        """Ray casting of every pixel (module docstring, stages 1-3).

        Returns ``t`` (H, W) float32 ray lengths (NaN: sky), the world ray direction planes
        ``(dE, dN, dU)`` and the (H, W, 4) DEM lookup ``[h, ∂h/∂x, ∂h/∂y, shade]`` at the hits.
        """
        R = np.asarray(R_world_cam, np.float64)
        C = np.asarray(C_world, np.float64)
        if R.shape != (3, 3) or C.shape != (3,):
            raise ValueError(f"R_world_cam/C_world: expected (3, 3)/(3,), got {R.shape}/{C.shape}")
        de, dn, du = self._directions(R)
        cst = self.caster
        # Stage 1: coarse march.
        cd = self._coarse_rays @ R.T
        # The coarse hits only seed Newton: a few refinement steps are plenty.
        tc = cst.march(np.broadcast_to(C, cd.shape), cd, refine=3)
        tc = tc.reshape(self._cv.size, self._cu.size)
        sky_c = np.isnan(tc)
        # Stage 2: interpolate and Newton on the full grid, in raster pixel units.
        t = cv2.remap(
            np.where(sky_c, 0.0, tc).astype(np.float32), self._up_x, self._up_y, cv2.INTER_LINEAR
        )
        inv = 1.0 / cst.res
        ox = np.float32((C[0] - cst.e0) * inv)
        oy = np.float32((C[1] - cst.n0) * inv)
        oz = np.float32(C[2])
        dx = de if inv == 1.0 else de * np.float32(inv)
        dy = dn if inv == 1.0 else dn * np.float32(inv)
        mx, my, g, gp, tmp = (np.empty_like(t) for _ in range(5))
        nan4 = (np.nan,) * 4
        for it in range(self.newton + 1):
            np.multiply(t, dx, out=mx)
            mx += ox
            np.multiply(t, dy, out=my)
            my += oy
            # Off the raster the lookup is NaN, so the residual test below rejects it.
            look = cv2.remap(
                self._dem4,
                mx,
                my,
                cv2.INTER_LINEAR,
                borderMode=cv2.BORDER_CONSTANT,
                borderValue=nan4,
            )
            np.multiply(t, du, out=g)
            g += oz
            g -= look[..., 0]
            if it == self.newton:
                break
            # g' = dU - dh/dx·dx - dh/dy·dy; clamped so a grazing ray cannot jump backwards.
            np.multiply(look[..., 1], dx, out=gp)
            np.multiply(look[..., 2], dy, out=tmp)
            gp += tmp
            np.subtract(du, gp, out=gp)
            np.minimum(gp, np.float32(-1e-3), out=gp)
            g /= gp
            t -= g
        # Stage 3: march the unresolved pixels one by one (vectorized over them).
        bad = ~(np.abs(g) < self.tol)  # NaN residual: off the raster
        bad |= t <= 0
        if sky_c.any():
            # Pixels amid coarse sky rays are sky; only the mixed band along the skyline is
            # marched again.
            sky_up = cv2.remap(sky_c.astype(np.float32), self._up_x, self._up_y, cv2.INTER_LINEAR)
            full_sky = sky_up > 0.999
            bad |= sky_up > 0
            bad &= ~full_sky
            t[full_sky] = np.nan
        ys, xs = np.nonzero(bad) if bad.any() else (np.zeros(0, np.intp),) * 2
        self.last_march = 0
        if ys.size:
            dd = np.stack([de[ys, xs], dn[ys, xs], du[ys, xs]], axis=1).astype(np.float64)
            # Rays that never enter the terrain's bounding box (the sky, and rays leaving the
            # map above its highest point) are sky without further work.
            b0, b1 = cst._box(np.broadcast_to(C, dd.shape), dd)
            enters = b1 > b0
            tf = np.full(ys.size, np.nan)
            tf[enters] = self._refine_subset(C, dd[enters], t[ys, xs][enters].astype(np.float64))
            todo = np.isnan(tf) & enters
            if todo.any():
                # Few pixels: afford denser sampling than the coarse stage (long grazing rays).
                # Many of them (a skyline band): far, near-horizontal rays where a coarser
                # sampling only blurs the terrain's far edge; few: sample densely.
                n_todo = int(todo.sum())
                samples = 96 if n_todo < 1000 else 32
                tf[todo] = cst.march(np.broadcast_to(C, dd[todo].shape), dd[todo], samples=samples)
                self.last_march = int(todo.sum())
            t[ys, xs] = tf
            ok = ~np.isnan(tf)
            if ok.any():
                p = C + tf[ok, None] * dd[ok]
                look[ys[ok], xs[ok]] = remap_points(
                    self._dem4,
                    (p[:, 0] - cst.e0) * inv,
                    (p[:, 1] - cst.n0) * inv,
                    cv2.INTER_LINEAR,
                    cv2.BORDER_REPLICATE,
                )
        self.last_fallback = int(ys.size)
        return t, (de, dn, du), look

    def _refine_subset(self, C: np.ndarray, d: np.ndarray, t0: np.ndarray) -> np.ndarray:
        """More Newton steps for the pixels the fine stage left unverified (float64).

        Accepted only if the residual falls under ``tol`` *and* a 12-sample check of the ray
        before the hit finds no terrain in front (Newton may converge behind a silhouette);
        the rest (NaN) are marched.
        """
        cst = self.caster
        inv = 1.0 / cst.res
        t = np.where(np.isfinite(t0) & (t0 > 0), t0, np.nan)
        g = np.full(t.shape, np.nan)
        for _ in range(5):
            p = C + t[:, None] * d
            lk = remap_points(
                self._dem4,
                (p[:, 0] - cst.e0) * inv,
                (p[:, 1] - cst.n0) * inv,
                cv2.INTER_LINEAR,
                cv2.BORDER_CONSTANT,
                np.nan,
            )
            g = p[:, 2] - lk[:, 0]
            gp = d[:, 2] - (lk[:, 1] * d[:, 0] + lk[:, 2] * d[:, 1]) * inv
            with np.errstate(invalid="ignore"):
                t = t - g / np.minimum(gp, -1e-3)
        p = C + t[:, None] * d
        with np.errstate(invalid="ignore"):
            good = (np.abs(p[:, 2] - cst.height(p[:, 0], p[:, 1])) < self.tol) & (t > 0)
        if good.any():
            idx = np.nonzero(good)[0]
            s = np.linspace(0.02, 0.97, 12)
            tt = t[idx, None] * s[None, :]
            pe = C[0] + tt * d[idx, 0:1]
            pn = C[1] + tt * d[idx, 1:2]
            pz = C[2] + tt * d[idx, 2:3]
            hz = cst.height(pe, pn)
            with np.errstate(invalid="ignore"):
                hidden = np.any(pz < hz, axis=1)
            good[idx[hidden]] = False
        return np.where(good, t, np.nan)

    def ground_points(self, R_world_cam: np.ndarray, C_world: np.ndarray) -> np.ndarray:
        """(H, W, 3) ENU ground point of every pixel (NaN for sky)."""
        t, (de, dn, du), _ = self.cast(R_world_cam, C_world)
        C = np.asarray(C_world, np.float64)
        return np.dstack([C[0] + t * de, C[1] + t * dn, C[2] + t * du])

    # ------------------------------------------------------------------ layers

    def layers(
        self,
        R_world_cam: np.ndarray,
        C_world: np.ndarray,
        t_now: float,
        rng: np.random.Generator,
    ) -> SceneLayers:
        """Scene layers (:class:`uav_sim.appearance.SceneLayers`) of one frame."""
        C = np.asarray(C_world, np.float64)
        t, (de, dn, du), look = self.cast(R_world_cam, C)
        sky = np.isnan(t)
        any_sky = bool(sky.any())
        ts = np.where(sky, np.float32(0.0), t) if any_sky else t
        terr = self.terrain
        ge = ts * de
        ge += np.float32(C[0])
        gn = ts * dn
        gn += np.float32(C[1])
        cr, tr = terr.cover, terr.texture
        cx = cv2.addWeighted(ge, 1.0 / cr.res, self._zero, 0.0, -cr.e0 / cr.res)
        cy = cv2.addWeighted(gn, 1.0 / cr.res, self._zero, 0.0, -cr.n0 / cr.res)
        cd = cv2.remap(self._cd4, cx, cy, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
        cover = np.ascontiguousarray(cd[..., 0])
        distractor = np.ascontiguousarray(cd[..., 1])
        if tr.res != cr.res or tr.e0 != cr.e0 or tr.n0 != cr.n0:
            cx = cv2.addWeighted(ge, 1.0 / tr.res, self._zero, 0.0, -tr.e0 / tr.res)
            cy = cv2.addWeighted(gn, 1.0 / tr.res, self._zero, 0.0, -tr.n0 / tr.res)
        tex8 = cv2.remap(tr.data, cx, cy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        texture = np.multiply(tex8, np.float32(1.0 / 255.0), dtype=np.float32)
        shade = np.ascontiguousarray(look[..., 3])
        if any_sky:
            cover[sky] = COVER_SKY
            distractor[sky] = 0
            shade[sky] = 1.0
        fire = np.zeros(t.shape, np.float32)
        for f in self.fires:
            if t_now >= f.start:
                self._draw_fire(f, C, R_world_cam, (de, dn, du), t, sky, ge, gn, fire, rng)
        return SceneLayers(cover, texture, fire, distractor, shade)

    def _fire_window(
        self, f: FireGeom, C: np.ndarray, R: np.ndarray, height: float
    ) -> tuple[int, int, int, int] | None:
        """Pixel bounding box of the fire's cylinder (own projection of its corners)."""
        r = f.radius * 1.05 + 0.2
        ang = np.linspace(0, 2 * np.pi, 12, endpoint=False)
        ring = np.stack([np.cos(ang) * r, np.sin(ang) * r], axis=1)
        pts = np.concatenate(
            [
                np.c_[ring + f.centre[:2], np.full(12, f.centre[2] - 0.5)],
                np.c_[ring + f.centre[:2], np.full(12, f.centre[2] + height + 0.2)],
            ]
        )
        Xc = (pts - C) @ np.asarray(R, np.float64)
        if np.all(Xc[:, 2] <= 0.1):
            return None
        if np.any(Xc[:, 2] <= 0.1):  # straddles the camera plane: take the whole image
            return 0, self.camera.height, 0, self.camera.width
        xy = Xc[:, :2] / Xc[:, 2:3]
        k1, k2, p1, p2, k3 = np.asarray(self.camera.dist, np.float64)
        r2 = (xy**2).sum(axis=1)
        rad = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = xy[:, 0] * rad + 2 * p1 * xy[:, 0] * xy[:, 1] + p2 * (r2 + 2 * xy[:, 0] ** 2)
        yd = xy[:, 1] * rad + p1 * (r2 + 2 * xy[:, 1] ** 2) + 2 * p2 * xy[:, 0] * xy[:, 1]
        K = self.camera.K
        u = K[0, 0] * xd + K[0, 1] * yd + K[0, 2]
        v = K[1, 1] * yd + K[1, 2]
        u0, u1 = int(np.floor(u.min())) - 2, int(np.ceil(u.max())) + 3
        v0, v1 = int(np.floor(v.min())) - 2, int(np.ceil(v.max())) + 3
        u0, v0 = max(u0, 0), max(v0, 0)
        u1, v1 = min(u1, self.camera.width), min(v1, self.camera.height)
        if u1 <= u0 or v1 <= v0:
            return None
        return v0, v1, u0, u1

    def _draw_fire(
        self,
        f: FireGeom,
        C: np.ndarray,
        R: np.ndarray,
        dirs: tuple[np.ndarray, np.ndarray, np.ndarray],
        t: np.ndarray,
        sky: np.ndarray,
        ge: np.ndarray,
        gn: np.ndarray,
        fire: np.ndarray,
        rng: np.random.Generator,
    ) -> None:
        height = f.flame_height * max(0.3, 1.0 + f.flicker * float(rng.standard_normal()))
        win = self._fire_window(f, C, R, max(height, f.flame_height * 1.5))
        if win is None:
            return
        v0, v1, u0, u1 = win
        # Burning base: ground points within the radius (occupancy falls off to the rim).
        de = ge[v0:v1, u0:u1] - np.float32(f.centre[0])
        dn = gn[v0:v1, u0:u1] - np.float32(f.centre[1])
        rho2 = (de * de + dn * dn) / np.float32(f.radius**2)
        base = np.where((rho2 <= 1.0) & ~sky[v0:v1, u0:u1], 0.35 + 0.4 * (1.0 - rho2), 0.0)
        occ = base.astype(np.float32)
        if height > 0.05:
            d = np.dstack([p[v0:v1, u0:u1] for p in dirs]).astype(np.float64)
            tg = np.where(sky[v0:v1, u0:u1], np.inf, t[v0:v1, u0:u1])
            cx, cy, cz = f.centre
            ex, ey = C[0] - cx, C[1] - cy
            a = d[..., 0] ** 2 + d[..., 1] ** 2
            b = 2 * (d[..., 0] * ex + d[..., 1] * ey)
            c = ex * ex + ey * ey - f.radius**2
            disc = b * b - 4 * a * c
            with np.errstate(divide="ignore", invalid="ignore"):
                sq = np.sqrt(np.maximum(disc, 0.0))
                ta = np.where(a > 1e-12, (-b - sq) / (2 * a), np.where(c <= 0, -np.inf, np.inf))
                tb = np.where(a > 1e-12, (-b + sq) / (2 * a), np.where(c <= 0, np.inf, -np.inf))
                za = (cz - C[2]) / d[..., 2]
                zb = (cz + height - C[2]) / d[..., 2]
            ta = np.maximum(ta, np.minimum(za, zb))
            tb = np.minimum(np.minimum(tb, np.maximum(za, zb)), tg)  # terrain in front hides
            ok = (disc >= 0) & (tb > ta) & (tb > 0)
            flame = np.zeros(ok.shape)
            if ok.any():
                ta, tb = np.maximum(ta[ok], 0.0), tb[ok]
                dd = d[ok]
                s = np.linspace(0.0, 1.0, 7)
                tt = ta[:, None] + (tb - ta)[:, None] * s[None, :]
                # Plus the ray's closest approach to the flame axis: where a thin tip is hit.
                a_ok = a[ok]
                t_axis = np.where(
                    a_ok > 1e-12, -(dd[:, 0] * ex + dd[:, 1] * ey) / np.maximum(a_ok, 1e-12), ta
                )
                tt = np.concatenate([tt, np.clip(t_axis, ta, tb)[:, None]], axis=1)
                px = C[0] + tt * dd[:, 0:1] - cx
                py = C[1] + tt * dd[:, 1:2] - cy
                zz = (C[2] + tt * dd[:, 2:3] - cz) / height
                rad = f.radius * np.clip(1.0 - zz, 0.0, 1.0) ** 0.8
                with np.errstate(divide="ignore", invalid="ignore"):
                    o = np.where(rad > 1e-6, 1.0 - np.hypot(px, py) / rad, 0.0)
                o = np.where((zz >= 0) & (zz <= 1), o, 0.0)
                flame[ok] = np.clip(o.max(axis=1), 0.0, 1.0)
            occ = np.maximum(occ, np.where(flame > 0, 0.3 + 0.7 * flame, 0.0).astype(np.float32))
        np.maximum(fire[v0:v1, u0:u1], occ, out=fire[v0:v1, u0:u1])

    # ------------------------------------------------------------------ images

    def render(
        self,
        R_world_cam: np.ndarray,
        C_world: np.ndarray,
        t_now: float,
        rng: np.random.Generator,
    ) -> Rendered:
        """Layers plus the appearance model's image for this camera's kind."""
        layers = self.layers(R_world_cam, C_world, t_now, rng)
        if self.camera.kind == "ir":
            image = render_ir(layers, rng)
        else:
            image = render_visual(layers, rng)
        return Rendered(image, layers)


def place_fires(
    fires: tuple[Fire, ...], ground_height: Callable[[np.ndarray, np.ndarray], np.ndarray]
) -> tuple[FireGeom, ...]:
    """Put each fire's base on the terrain (``ground_height(e, n)``)."""
    out = []
    for f in fires:
        z = float(ground_height(np.array([f.position[0]]), np.array([f.position[1]]))[0])
        out.append(
            FireGeom(
                centre=np.array([f.position[0], f.position[1], z]),
                radius=f.radius,
                flame_height=f.flame_height,
                flicker=f.flicker,
                start=f.start,
            )
        )
    return tuple(out)


def encode_jpeg(image: np.ndarray, quality: int) -> bytes:
    """JPEG bytes of an RGB or grey ``uint8`` image (BGR only here, at the I/O edge)."""
    if not 1 <= int(quality) <= 100:
        raise ValueError(f"quality: expected 1..100, got {quality}")
    img = cv2.cvtColor(image, cv2.COLOR_RGB2BGR) if image.ndim == 3 else image
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    return buf.tobytes()


def encode_mask_png(mask: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", np.where(mask, 255, 0).astype(np.uint8))
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()
