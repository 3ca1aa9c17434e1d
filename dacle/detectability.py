"""Eq. 12's detection probability from the geometry of a look (§4.2.3 made quantitative).

The paper applies eq. 12 with the camera's characterized ``P_D`` to every alarm "in the field of
view". That ``P_D`` was measured on fires that fill many pixels; a fire of a few pixels, seen far
away or at a grazing angle, or an alarm whose uncertainty ellipse lies partly outside the image,
is much less likely to be detected, and one look "in view but not seen" must say that much less.
Here the ``P_D`` of a look at an alarm is

.. math::

    P_D^{geo} = P_D \\; s(n_{px}) \\; g(\\gamma) \\; f_{in}

* ``n_px``, the fire's expected size in pixels: a base disc of radius ``r`` m with flames
  ``k·r`` tall at slant distance ``d`` seen ``γ`` above the horizon,
  ``n_px = (f/d)² (π r² sin γ + r·k r·cos γ)`` with ``f`` the focal length in pixels. ``r`` is
  the smallest fire the watch must find, or, when the alarm's own measures say it is larger,
  ``extent_share`` of the radius they measured (:func:`equivalent_radius`, inverting the same
  formula on each measure's blob): a camera that saw a 4 m hot patch makes another look at it
  that finds nothing strong evidence, which a 0.3 m fire far away would not be;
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

from comets_core.config import STRICT, NonNegativeReal, PositiveReal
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
    extent_share: NonNegativeReal = Field(
        0.5,
        description="share of the radius an alarm's measures found that a miss expects to see "
        "(another sensor, or part of the object hidden, may show less); 0: fire_radius only",
    )


def _area_factor(elevation: np.ndarray, model: Detectability) -> np.ndarray:
    """``π sin γ + k cos γ``: the seen area of a unit-radius fire (disc plus flames)."""
    sin_g = np.clip(np.sin(elevation), 0.0, 1.0)
    cos_g = np.sqrt(1.0 - sin_g**2)
    return math.pi * sin_g + model.flame_ratio * cos_g


def equivalent_radius(
    focal_px: float,
    distance: np.ndarray,
    elevation: np.ndarray,
    area_px: np.ndarray,
    model: Detectability,
) -> np.ndarray:
    """Radius (m) of the model fire that covers ``area_px`` pixels: :func:`pixels_on_target`
    inverted.

    Examples
    --------
    >>> import numpy as np
    >>> m = Detectability()
    >>> n = pixels_on_target(400.0, np.array([60.0]), np.array([0.6]), m, radius=np.array([2.0]))
    >>> np.round(equivalent_radius(400.0, np.array([60.0]), np.array([0.6]), n, m), 6)
    array([2.])
    """
    d = np.maximum(np.asarray(distance, dtype=np.float64), 1e-3)
    a = np.maximum(np.asarray(area_px, dtype=np.float64), 0.0)
    return (d / focal_px) * np.sqrt(a / np.maximum(_area_factor(elevation, model), 1e-9))


def pixels_on_target(
    focal_px: float,
    distance: np.ndarray,
    elevation: np.ndarray,
    model: Detectability,
    radius: np.ndarray | None = None,
) -> np.ndarray:
    """Expected pixels of a fire of ``radius`` m (default the model's smallest fire) at
    ``distance`` m seen ``elevation`` rad from above."""
    r = model.fire_radius if radius is None else np.asarray(radius, dtype=np.float64)
    d = np.maximum(np.asarray(distance, dtype=np.float64), 1e-3)
    return (focal_px / d) ** 2 * r * r * _area_factor(elevation, model)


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


def look_geometry(view: View, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Slant distance (m) and elevation (rad, camera above the point) of ``view`` at each point."""
    x = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    v = np.asarray(view.position, dtype=np.float64) - x
    d = np.linalg.norm(v, axis=1)
    return d, np.arcsin(np.clip(v[:, 2] / np.maximum(d, 1e-9), -1.0, 1.0))


def geometric_pd(
    view: View,
    positions: np.ndarray,
    covs: np.ndarray,
    pd: float,
    pf: float,
    model: Detectability,
    measured_radius: np.ndarray | None = None,
) -> np.ndarray:
    """``P_D^{geo}`` of ``view`` for each alarm ``(L,)`` (module docstring), in ``[pf, pd]``.

    ``measured_radius`` (m, NaN where unknown) is the radius each alarm's measures found; a
    look expects ``max(fire_radius, extent_share · measured_radius)``.
    """
    x = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    d, elevation = look_geometry(view, x)
    radius = np.full(len(x), model.fire_radius)
    if measured_radius is not None:
        seen = np.nan_to_num(np.asarray(measured_radius, dtype=np.float64), nan=0.0)
        radius = np.maximum(radius, model.extent_share * seen)
    focal = float(view.camera.K[0, 0])
    s = pd_of_pixels(pixels_on_target(focal, d, elevation, model, radius), model)
    g = np.clip(np.sin(elevation) / math.sin(model.min_elevation), 0.0, 1.0)
    f = share_in_view(view, x, covs)
    return np.maximum(pf, pd * s * g * f)
