"""The fire sensor's detection model over its field of view (paper §4.1.2).

The paper says only that "the actual values of P_D and P_F in equations (5) and (6) depend on the
relative position of cell i respect to the sensor. Both values decrease with the distance from
the cell to the sensor and with the angles that the cell forms with the sensor". The model here
makes that precise and configurable:

* a sensitivity weight ``w`` in [0, 1], 1 on the axis at zero range, 0 on the border of the field
  of view::

      w = (1 - (r / R)^a_r) * (1 - (2|α| / h)^a_h) * (1 - (2|β| / v)^a_v)

  with ``r`` the cell's range, ``α``/``β`` its horizontal/vertical off-axis angles, ``R`` the
  maximum range and ``h``/``v`` the apertures of the reading (exponents default to 2);
* ``P_F(w) = P_F0 · (1 - c·(1 - w))`` (false alarms attributed to a cell fall towards the border)
  and ``P_D(w) = P_F(w) + w · (P_D0 - P_F0)``, so both decrease away from the axis and meet at
  the border, where a reading carries no information (eqs. 5 and 6 leave the cell unchanged);
* both clamped into ``[eps, 1 - eps]`` so no reading can drive a cell to exactly 0 or 1.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field
from pydantic.dataclasses import dataclass as pydantic_dataclass

from comets_core.config import STRICT, Real


@pydantic_dataclass(frozen=True, config=STRICT)
class FireSensorModel:
    """``P_D``/``P_F`` of the fire sensor as a function of range and off-axis angles (§4.1.2).

    Parameters
    ----------
    pd0, pf0
        Detection and false-alarm probabilities on the axis at zero range.
    edge_pf_factor
        ``c``: the fraction by which ``P_F`` falls from the axis to the border of the view.
    range_exp, h_exp, v_exp
        Exponents of the range and angle fall-offs (2: flat near the axis, steep at the border).
    eps
        Margin keeping ``P_D``/``P_F`` inside ``[eps, 1 - eps]``.
    """

    pd0: Real = Field(0.7, description="P_D on the axis at zero range")
    pf0: Real = Field(0.2, description="P_F on the axis at zero range")
    edge_pf_factor: Real = Field(0.5, description="c: fraction P_F falls to the view's border")
    range_exp: Real = Field(2.0, description="exponent of the range fall-off")
    h_exp: Real = Field(2.0, description="exponent of the horizontal off-axis fall-off")
    v_exp: Real = Field(2.0, description="exponent of the vertical off-axis fall-off")
    eps: Real = Field(0.01, description="P_D and P_F are kept in [eps, 1 - eps]")

    def __post_init__(self) -> None:
        for name in ("pd0", "pf0", "edge_pf_factor"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"FireSensorModel.{name}={value} outside [0, 1]")
        if self.pd0 <= self.pf0:
            raise ValueError(f"FireSensorModel: pd0={self.pd0} must exceed pf0={self.pf0}")
        if min(self.range_exp, self.h_exp, self.v_exp) <= 0:
            raise ValueError("FireSensorModel: exponents must be positive")
        if not 0.0 <= self.eps < 0.5:
            raise ValueError(f"FireSensorModel.eps={self.eps} outside [0, 0.5)")

    def weight(
        self,
        rng: np.ndarray,
        off_h: np.ndarray,
        off_v: np.ndarray,
        max_range: float,
        h_aperture: float,
        v_aperture: float,
    ) -> np.ndarray:
        """Sensitivity ``w`` in [0, 1] (0 outside the field of view)."""
        wr = 1.0 - (rng / max_range) ** self.range_exp
        wh = 1.0 - (2.0 * np.abs(off_h) / h_aperture) ** self.h_exp
        wv = 1.0 - (2.0 * np.abs(off_v) / v_aperture) ** self.v_exp
        return np.clip(wr, 0.0, 1.0) * np.clip(wh, 0.0, 1.0) * np.clip(wv, 0.0, 1.0)

    def pd_pf(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(P_D, P_F)`` for sensitivity ``w`` (module docstring), clamped into the margin."""
        pf = self.pf0 * (1.0 - self.edge_pf_factor * (1.0 - w))
        pd = pf + w * (self.pd0 - self.pf0)
        lo, hi = self.eps, 1.0 - self.eps
        return np.clip(pd, lo, hi), np.clip(pf, lo, hi)

    def pd_pf_inside(
        self,
        rng: np.ndarray,
        off_h: np.ndarray,
        off_v: np.ndarray,
        max_range: float,
        h_aperture: float,
        v_aperture: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`weight` then :meth:`pd_pf`, exact for cells inside the view (grid hot path).

        Inside the view every factor of ``w`` is already in [0, 1], so no clipping is needed;
        ``P_D``/``P_F`` are linear in ``w``, so their clamp is needed only if the model's own
        extremes leave the margin. Values outside the view are meaningless (masked by callers).
        """

        def fall(x: np.ndarray, scale: float, exp: float) -> np.ndarray:
            u = x * (1.0 / scale)
            return 1.0 - (u * u if exp == 2.0 else np.abs(u) ** exp)

        w = fall(rng, max_range, self.range_exp)
        w *= fall(off_h, 0.5 * h_aperture, self.h_exp)
        w *= fall(off_v, 0.5 * v_aperture, self.v_exp)
        base = self.pf0 * (1.0 - self.edge_pf_factor)  # P_F = P_D at the border
        pf = base + (self.pf0 * self.edge_pf_factor) * w
        pd = pf + (self.pd0 - self.pf0) * w
        lo, hi = self.eps, 1.0 - self.eps
        if base < lo or self.pd0 > hi:
            return np.clip(pd, lo, hi), np.clip(pf, lo, hi)
        return pd, pf
