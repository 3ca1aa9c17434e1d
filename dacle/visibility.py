"""Is an alarm in a camera's view? The condition of eq. 12's negative information (§4.2.3).

Eq. 12 lowers an alarm's probability when the alarm "is in the field of view of the camera" and
no measure of that camera was associated to it. "In view" is made precise here, from the AIIP's
:class:`~comets_core.messages.View` of the processed frame, as all of:

1. in front of the camera (positive depth in the optical frame);
2. inside the image, at least ``margin_px`` pixels from its border (pinhole + distortion via
   :func:`comets_core.frames.project`, the project's one camera model);
3. within the camera's ``max_range``;
4. not hidden by terrain: the segment camera → alarm stays above the DEM (with ``clearance``),
   except in its last ``end_margin`` metres where it meets the ground the alarm lies on.
"""

from __future__ import annotations

import numpy as np

from comets_core.dem import DEM
from comets_core.frames import project
from comets_core.messages import View


def in_image(
    view: View, points: np.ndarray, margin_px: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """``(inside, in_front)`` masks of world points ``(L, 3)`` for the camera of ``view``."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    cam = view.camera
    uv, front = project(pts, view.R_world_cam, view.position, cam.K, cam.dist)
    with np.errstate(invalid="ignore"):
        inside = (
            front
            & (uv[:, 0] >= margin_px)
            & (uv[:, 0] <= cam.width - 1 - margin_px)
            & (uv[:, 1] >= margin_px)
            & (uv[:, 1] <= cam.height - 1 - margin_px)
        )
    return inside, front


def terrain_clear(
    dem: DEM,
    origin: np.ndarray,
    points: np.ndarray,
    *,
    step: float | None = None,
    clearance: float = 0.5,
    end_margin: float = 3.0,
) -> np.ndarray:
    """True where the segment ``origin → point`` is not hidden by the terrain.

    Samples every ``step`` metres (default half a DEM cell) along each segment, vectorized over
    points and samples; terrain outside the DEM does not occlude.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    o = np.asarray(origin, dtype=np.float64).reshape(3)
    if pts.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    step = 0.5 * dem.resolution if step is None else float(step)
    seg = pts - o
    length = np.linalg.norm(seg, axis=1)
    n = max(int(np.ceil(length.max() / step)), 1)
    s = (np.arange(n) + 0.5) / n  # fractions along each segment
    samples = o + s[None, :, None] * seg[:, None, :]  # (L, n, 3)
    ground = dem.height(samples[..., 0], samples[..., 1])
    near_end = (1.0 - s)[None, :] * length[:, None] < end_margin
    with np.errstate(invalid="ignore"):
        blocked = (ground > samples[..., 2] - clearance) & ~near_end
    return ~np.any(blocked, axis=1)


def alarms_in_view(
    view: View,
    points: np.ndarray,
    dem: DEM | None = None,
    *,
    margin_px: float = 0.0,
    clearance: float = 0.5,
    end_margin: float = 3.0,
) -> np.ndarray:
    """Mask of alarms ``(L, 3)`` the camera of ``view`` could see (module docstring, 1-4)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    inside, _ = in_image(view, pts, margin_px)
    inside &= np.linalg.norm(pts - view.position, axis=1) <= view.max_range
    if dem is not None and np.any(inside):
        idx = np.flatnonzero(inside)
        clear = terrain_clear(
            dem, view.position, pts[idx], clearance=clearance, end_margin=end_margin
        )
        inside[idx[~clear]] = False
    return inside
