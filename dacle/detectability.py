"""Eq. 12's detection probability from the geometry of a look (§4.2.3 made quantitative).

The paper applies eq. 12 with the camera's characterized ``P_D`` to every alarm "in the field of
view". That ``P_D`` was measured on fires that fill many pixels; a fire of a few pixels, seen far
away or at a grazing angle, or an alarm whose uncertainty ellipse lies partly outside the image,
is much less likely to be detected, and one look "in view but not seen" must say that much less.
Here the ``P_D`` of a look at an alarm is

.. math::

    P_D^{geo} = P_D \\; s(n_{px}) \\; g(\\gamma) \\; f_{in}

* ``n_px``, the fire's expected size in pixels: the smallest fire the watch must find (base disc
  of radius ``r`` m, flames ``k·r`` tall) at slant distance ``d`` seen ``γ`` above the horizon,
  ``n_px = (f/d)² (π r² sin γ + r·k r·cos γ)`` with ``f`` the focal length in pixels;
* ``s(n) = 1 / (1 + (n50/n)^(1/w))``, the detector's P_D against pixels on target (logistic in
  ``ln n``), ``n50`` the size found half the time; its limits (``min_area``, ``core_min``) are in
  these terms, and :func:`aiip.pixels_on_target.pd_by_pixels` measures the curve
  (``comets characterize`` reports it);
* ``g(γ) = min(1, sin γ / sin γ_min)``: a grazing look sees a ground fire through vegetation and
  relief, if at all;
* ``f_in``, the share of the alarm's horizontal uncertainty (24 equal-probability points of its
  Gaussian on three rings) that projects inside the image within the camera's range.

``P_D^{geo}`` is kept ≥ ``P_F`` (a look never counts *for* an alarm it did not see). The
detection update (eq. 11) keeps the camera's characterized ``P_D``: a measure exists, so the
fire was big enough to be seen. ``TrackerConfig(geometric_pd=False)`` restores the paper's
constant ``P_D`` over the binary "in view" test of :mod:`dacle.visibility`.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field
from pydantic.dataclasses import dataclass as pydantic_dataclass

from comets_core.config import STRICT, PositiveReal
from comets_core.messages import View
from dacle.visibility import in_image

# three rings of equal probability (1/3 each) of a 2-D standard normal, 8 points per ring
_RING_Q = np.array([1.0 / 6.0, 0.5, 5.0 / 6.0])
_RING_R = np.sqrt(-2.0 * np.log(1.0 - _RING_Q))
_ANG = np.arange(8) * (2 * math.pi / 8)
UNIT_POINTS = np.concatenate(
    [
        r * np.column_stack([np.cos(_ANG + 0.4 * k), np.sin(_ANG + 0.4 * k)])
        for k, r in enumerate(_RING_R)
    ]
)  # (24, 2), each point weight 1/24


@pydantic_dataclass(frozen=True, config=STRICT)
class Detectability:
    """Parameters of ``P_D^{geo}`` (module docstring); metres, pixels, radians."""

    fire_radius: PositiveReal = Field(0.3, description="m: the smallest fire the watch must find")
    flame_ratio: PositiveReal = Field(2.5 / 1.5, description="flame height / base radius (Lousã)")
    n50: PositiveReal = Field(
        15.0, description="pixels on target found half the time (comets characterize --looks)"
    )
    width: PositiveReal = Field(0.15, description="logistic width in ln(pixels)")
    min_elevation: PositiveReal = Field(
        math.radians(10.0), description="rad: looks lower than this graze the ground"
    )


def pixels_on_target(
    focal_px: float, distance: np.ndarray, elevation: np.ndarray, model: Detectability
) -> np.ndarray:
    """Expected pixels of the model's fire at ``distance`` m seen ``elevation`` rad from above."""
    r = model.fire_radius
    h = model.flame_ratio * r
    d = np.maximum(np.asarray(distance, dtype=np.float64), 1e-3)
    sin_g = np.clip(np.sin(elevation), 0.0, 1.0)
    cos_g = np.sqrt(1.0 - sin_g**2)
    area = math.pi * r * r * sin_g + r * h * cos_g
    return (focal_px / d) ** 2 * area


def pd_of_pixels(n: np.ndarray, model: Detectability) -> np.ndarray:
    """The detector's ``P_D`` relative to its characterized value at ``n`` pixels on target."""
    n = np.maximum(np.asarray(n, dtype=np.float64), 1e-9)
    return 1.0 / (1.0 + (model.n50 / n) ** (1.0 / model.width))


def share_in_view(view: View, positions: np.ndarray, covs: np.ndarray) -> np.ndarray:
    """Share of each alarm's horizontal Gaussian inside the image and within range, ``(L,)``."""
    x = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    C = np.asarray(covs, dtype=np.float64).reshape(-1, 3, 3)
    if len(x) == 0:
        return np.zeros(0)
    ch = np.linalg.cholesky(C[:, :2, :2] + 1e-9 * np.eye(2))  # (L, 2, 2)
    off = np.einsum("lij,pj->lpi", ch, UNIT_POINTS)  # (L, 24, 2)
    pts = np.repeat(x[:, None, :], len(UNIT_POINTS), axis=1)
    pts[..., :2] += off
    flat = pts.reshape(-1, 3)
    inside, _ = in_image(view, flat)
    inside &= np.linalg.norm(flat - view.position, axis=1) <= view.max_range
    return inside.reshape(len(x), -1).mean(axis=1)


def geometric_pd(
    view: View, positions: np.ndarray, covs: np.ndarray, pd: float, pf: float, model: Detectability
) -> np.ndarray:
    """``P_D^{geo}`` of ``view`` for each alarm ``(L,)`` (module docstring), in ``[pf, pd]``."""
    x = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    v = np.asarray(view.position, dtype=np.float64) - x
    d = np.linalg.norm(v, axis=1)
    elevation = np.arcsin(np.clip(v[:, 2] / np.maximum(d, 1e-9), -1.0, 1.0))
    focal = float(view.camera.K[0, 0])
    s = pd_of_pixels(pixels_on_target(focal, d, elevation, model), model)
    g = np.clip(np.sin(elevation) / math.sin(model.min_elevation), 0.0, 1.0)
    f = share_in_view(view, x, covs)
    return np.maximum(pf, pd * s * g * f)
