"""Geolocation of image blobs on the DEM with uncertainty (paper §3.2, eq. 1, Figure 7).

``x_m = f(o, x_s, D)``: the pixel ``o`` is turned into a world ray through the camera model of
:mod:`comets_core.frames` at the pose ``x_s``, and the ray is cast onto the map ``D``
(:func:`comets_core.dem.intersect_rays`). The Unscented Transform (:mod:`aiip.unscented`)
propagates the pose covariance C_s (8×8 over ``POSE_STATE``), the pixel covariance C_o (2×2) and
the DEM's height error into ``[x_m, C_m]``. The UT state is 11-D::

    [E, N, U, roll, pitch, yaw, pan, tilt, u, v, dh]

Choices the paper leaves open (docs/geometry.md):

* **Grazing rays.** When the mean ray hits the terrain but some sigma points do not (they
  leave the map, pass over a ridge into the sky, or exceed ``max_range``), the UT would need the
  image of a point that does not exist. Such a measure is **rejected** with a reason (it is the
  far, shallow-angle case whose spread would be hundreds of metres anyway); nothing is emitted
  that a consumer could mistake for a valid ``C_m``.
* **SPD.** With the default non-negative weights (``alpha = 1, beta = 2, kappa = 0``) ``C_m`` is
  semi-definite by construction; it is then symmetrized and its eigenvalues floored at
  ``min_std²`` (default 1 cm) so that degenerate inputs (zero pose noise) still give a valid
  covariance for :class:`comets_core.messages.FireMeasure`.
* **Flame height.** A flame's centroid lies above its base; geolocating it puts the fire behind
  its true position. :func:`blob_base_pixel` returns the blob's lowest part along the image's
  projection of the world's down direction, which is what the AIIP node should geolocate.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from aiip.unscented import combine, matrix_sqrt, merwe_weights
from comets_core import frames
from comets_core.dem import DEM, intersect_rays
from comets_core.messages import CameraInfo, Pose
from comets_core.validation import check_covariance

STATE = ("E", "N", "U", "roll", "pitch", "yaw", "pan", "tilt", "u", "v", "dh")
DEFAULT_MAX_RANGE = 3000.0


class GeoResult(NamedTuple):
    """``[x_m, C_m]`` of one blob; ``ok`` False (NaN position/cov) with a ``reason`` otherwise."""

    position: np.ndarray
    cov: np.ndarray
    ok: bool
    reason: str
    hits: int = 0  # sigma points that hit the terrain (of 2n + 1 = 23)


def _failed(reason: str, hits: int = 0) -> GeoResult:
    return GeoResult(np.full(3, np.nan), np.full((3, 3), np.nan), False, reason, hits)


def project_states(
    states: np.ndarray, camera: CameraInfo, dem: DEM, max_range: float = DEFAULT_MAX_RANGE
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 1 vectorized over states ``(S, 11)`` (module docstring for the layout).

    Returns ``(points (S, 3), hit (S,))``; points are NaN where the ray misses the terrain.
    """
    X = np.asarray(states, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] != len(STATE):
        raise ValueError(f"states: expected (S, {len(STATE)}), got {X.shape}")
    R, C = frames.camera_pose(X[:, 0:3], X[:, 3:6], X[:, 6], X[:, 7], camera)
    d = frames.pixel_rays(X[:, 8:10], R, camera.K, camera.dist)
    return intersect_rays(dem, C, d, max_range, height_offset=X[:, 10])


def geolocate_pixel(
    pixel: np.ndarray,
    pose: Pose,
    camera: CameraInfo,
    dem: DEM,
    max_range: float = DEFAULT_MAX_RANGE,
) -> tuple[np.ndarray, bool]:
    """Eq. 1 without uncertainty: the terrain point seen at ``pixel`` from ``pose``."""
    state = np.concatenate(
        [pose.position, pose.attitude, [pose.pan, pose.tilt], np.asarray(pixel, float), [0.0]]
    )
    pts, hit = project_states(state[None], camera, dem, max_range)
    return pts[0], bool(hit[0])


def _pixel(pixel: np.ndarray, camera: CameraInfo) -> np.ndarray:
    p = np.asarray(pixel, dtype=np.float64)
    if p.shape != (2,) or not np.all(np.isfinite(p)):
        raise ValueError(f"pixel: expected finite [u, v], got {pixel!r}")
    return p


def _cov(value: np.ndarray, n: int, name: str) -> np.ndarray:
    # square, finite, symmetric; definiteness is the unscented transform's to check
    return check_covariance(value, n, name, definite="any")


def geolocate_blob(
    pixel: np.ndarray,
    C_o: np.ndarray,
    pose: Pose,
    camera: CameraInfo,
    dem: DEM,
    *,
    max_range: float = DEFAULT_MAX_RANGE,
    alpha: float = 1.0,
    beta: float = 2.0,
    kappa: float = 0.0,
    min_std: float = 0.01,
) -> GeoResult:
    """``[x_m, C_m]`` of an image point by eq. 1 and the Unscented Transform (§3.2).

    Parameters
    ----------
    pixel
        [u, v] of the blob point to geolocate (see :func:`blob_base_pixel`).
    C_o
        2×2 pixel covariance (px²).
    pose
        navigation estimate with its 8×8 covariance C_s (``pose.cov``).
    camera
        intrinsics and mount; dem : the map D with its ``height_std``.
    max_range
        metres along the ray beyond which nothing counts as a hit.
    alpha, beta, kappa
        UT scaling (defaults keep C_m SPD, module docstring).
    min_std
        eigenvalue floor of C_m, in metres.

    Returns
    -------
    GeoResult; ``ok`` is False with a reason when the mean ray misses the terrain or when some
    sigma points do (grazing geometry), never a half-valid covariance.
    """
    o = _pixel(pixel, camera)
    return geolocate_blobs(
        o[None],
        C_o,
        pose,
        camera,
        dem,
        max_range=max_range,
        alpha=alpha,
        beta=beta,
        kappa=kappa,
        min_std=min_std,
    )[0]


def geolocate_blobs(
    pixels: np.ndarray,
    C_o: np.ndarray,
    pose: Pose,
    camera: CameraInfo,
    dem: DEM,
    *,
    max_range: float = DEFAULT_MAX_RANGE,
    alpha: float = 1.0,
    beta: float = 2.0,
    kappa: float = 0.0,
    min_std: float = 0.01,
) -> list[GeoResult]:
    """:func:`geolocate_blob` for all blobs of one frame at once (one ray cast for all).

    ``pixels`` (B, 2); ``C_o`` one 2×2 covariance or one per blob (B, 2, 2). The joint
    covariance is block-diagonal (pose, pixel, DEM), so its Cholesky factor is the
    block-diagonal of the blocks' factors: the pose block is factored once for every blob, and
    the sigma points equal those of :func:`aiip.unscented.sigma_points` on the full 11-D state.
    """
    pix = np.asarray(pixels, dtype=np.float64)
    if pix.ndim != 2 or pix.shape[1] != 2 or not np.all(np.isfinite(pix)):
        raise ValueError(f"pixels: expected finite (B, 2) [u, v], got shape {pix.shape}")
    nb = pix.shape[0]
    Co = np.asarray(C_o, dtype=np.float64)
    if Co.shape == (2, 2):
        Co = np.broadcast_to(_cov(Co, 2, "C_o"), (nb, 2, 2))
    elif Co.shape == (nb, 2, 2):
        for c in Co:
            _cov(c, 2, "C_o")
    else:
        raise ValueError(f"C_o: expected 2×2 or ({nb}, 2, 2), got {Co.shape}")
    Cs = _cov(pose.cov, 8, "pose.cov")
    out: list[GeoResult | None] = [None] * nb
    inside = (
        (pix[:, 0] >= 0)
        & (pix[:, 0] <= camera.width - 1)
        & (pix[:, 1] >= 0)
        & (pix[:, 1] <= camera.height - 1)
    )
    for i in np.flatnonzero(~inside):
        out[i] = _failed(
            f"pixel {pix[i].tolist()} outside the {camera.width}×{camera.height} image"
        )
    idx = np.flatnonzero(inside)
    if idx.size:
        n = len(STATE)
        base = np.concatenate([pose.position, pose.attitude, [pose.pan, pose.tilt]])
        x0 = np.column_stack([np.tile(base, (idx.size, 1)), pix[idx], np.zeros(idx.size)])
        if np.ndim(dem.height_std) == 0:
            dh_std = np.full(idx.size, float(dem.height_std))
        else:  # the height error where the mean ray lands: one extra cast
            p0, hit0 = project_states(x0, camera, dem, max_range)
            dh_std = np.where(hit0, dem.height_std_at(p0[:, 0], p0[:, 1]), 0.0)
        wm, wc = merwe_weights(n, alpha, beta, kappa)
        lam = alpha * alpha * (n + kappa) - n
        L = np.zeros((idx.size, n, n))
        L[:, :8, :8] = matrix_sqrt(Cs)
        L[:, 8:10, 8:10] = np.stack([matrix_sqrt(c) for c in Co[idx]])  # per blob, 2×2
        L[:, 10, 10] = dh_std
        offs = np.sqrt(n + lam) * np.swapaxes(L, 1, 2)  # rows: columns of L
        X = np.concatenate([x0[:, None, :], x0[:, None, :] + offs, x0[:, None, :] - offs], axis=1)
        pts, hit = project_states(X.reshape(-1, n), camera, dem, max_range)
        pts = pts.reshape(idx.size, 2 * n + 1, 3)
        hit = hit.reshape(idx.size, 2 * n + 1)
        miss = "the pixel's ray misses the terrain (sky, off the map or beyond range)"
        for k, i in enumerate(idx):  # loop over blobs (a handful per frame)
            n_hit = int(hit[k].sum())
            if not hit[k, 0]:  # the centre sigma point is the mean ray
                out[i] = _failed(miss, n_hit)
            elif n_hit < hit.shape[1]:
                out[i] = _failed(
                    f"{hit.shape[1] - n_hit} of {hit.shape[1]} sigma points miss the terrain "
                    "(grazing ray); measure rejected",
                    n_hit,
                )
            else:
                mean, cov = combine(pts[k], wm, wc)
                w, V = np.linalg.eigh(cov)
                cov = (V * np.maximum(w, min_std * min_std)) @ V.T
                out[i] = GeoResult(mean, 0.5 * (cov + cov.T), True, "", n_hit)
    return out  # type: ignore[return-value]


def blob_base_pixel(
    pixels: np.ndarray,
    pose: Pose,
    camera: CameraInfo,
    percentile: float = 95.0,
    *,
    centre: bool = True,
) -> np.ndarray:
    """The image point of a blob's base (flame-height bias, module docstring).

    Flames rise along world up; a camera with roll or looking steeply down does not see "up" as
    the image's -v axis, so the direction is computed: the centroid's ray is followed 100 m, the
    point and a point 1 m below it are projected, and the blob's pixels are ordered along that
    image direction (``s``) and across it (``w``). The lowest part is the ``percentile`` of
    ``s`` (robust to stray pixels, where the maximum is not): the *near rim* of the burning base.

    With ``centre`` the point is moved up from the near rim to the base's centre: the base disc
    is seen as an ellipse whose half-width ``a`` (half the 5-95 % spread of ``w`` over the
    lowest third of the blob, where a cone of flame is widest) and whose half-height is
    ``a · sin(depression)`` of the ray; otherwise geolocation lands one base radius in front of
    the fire.

    Parameters
    ----------
    pixels
        (N, 2) ``[u, v]`` of the blob's pixels, or an ``H×W`` boolean mask.
    """
    pix = np.asarray(pixels)
    if pix.dtype == bool and pix.ndim == 2:
        v, u = np.nonzero(pix)
        pix = np.column_stack([u, v]).astype(np.float64)
    pix = np.asarray(pix, dtype=np.float64)
    if pix.ndim != 2 or pix.shape[1] != 2 or pix.shape[0] == 0:
        raise ValueError(f"pixels: expected a non-empty (N, 2) array or mask, got {pix.shape}")
    centroid = pix.mean(axis=0)
    R, C = frames.camera_pose(pose.position, pose.attitude, pose.pan, pose.tilt, camera)
    ray = frames.pixel_rays(centroid, R, camera.K, camera.dist)
    p = C + 100.0 * ray
    uv, front = frames.project(np.stack([p, p - [0.0, 0.0, 1.0]]), R, C, camera.K, camera.dist)
    down = uv[1] - uv[0]
    norm = float(np.hypot(*down)) if front.all() else 0.0
    if not np.isfinite(norm) or norm < 1e-9:  # looking straight down: "down" is the view axis
        return centroid
    down /= norm
    s = (pix - centroid) @ down
    s_low = float(np.percentile(s, percentile))
    base = centroid + s_low * down
    if not centre or pix.shape[0] < 6:
        return base
    across = np.array([-down[1], down[0]])
    lo, hi = float(s.min()), float(s.max())
    bottom = s >= hi - (hi - lo) / 3.0
    w = (pix[bottom] - centroid) @ across
    a = 0.5 * float(np.percentile(w, 95) - np.percentile(w, 5))
    depression = float(np.clip(-ray[2], 0.0, 1.0))  # sin of the angle below the horizon
    return base - a * depression * down
