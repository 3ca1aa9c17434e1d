"""Fire segmentation of radiometric infrared frames by physical thresholds (paper §3.1.2).

A radiometric camera gives temperatures, not AGC-scaled grey levels, so the rule can be
physical: a pixel is fire above ``segment_c`` and a region is confirmed with ``core_min``
pixels above ``core_c`` (``core_min`` is the IR model's). Frames arrive as 16-bit TIFF counts
or as float TIFF temperatures:

* ``uint16`` counts: ``T[K] = counts * kelvin_per_count + offset_k``; the default 0.01 K per
  count, offset 0 is the common "T-linear, high resolution" 16-bit format (FLIR and others;
  it tops out at 655 K = 382 °C; 0.04 K per count in low resolution, for hotter scenes); other
  cameras: set the scale.
* ``float32`` / ``float64``: temperatures in degrees Celsius (``float_unit="celsius"``) or kelvin.

Defaults: fire above 90 °C, confirmed by ``core_min`` (the model's, 3) pixels above 140 °C.
Sun-heated roofs and rocks stay below about 80 °C; flaming fronts are several hundred degrees,
but a fire that fills only part of a pixel reads much cooler, and many cameras' high-gain range
ends near 150 °C.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["RadiometricRule"]

_KELVIN = 273.15


@dataclass(frozen=True)
class RadiometricRule:
    """Scale of radiometric frames and the physical fire thresholds (module notes)."""

    kelvin_per_count: float = 0.01
    offset_k: float = 0.0
    float_unit: str = "celsius"
    segment_c: float = 90.0
    core_c: float = 140.0

    def __post_init__(self) -> None:
        if self.float_unit not in ("celsius", "kelvin"):
            raise ValueError(f"float_unit: expected 'celsius' or 'kelvin', got {self.float_unit!r}")
        if not self.kelvin_per_count > 0 or not self.core_c >= self.segment_c:
            raise ValueError("kelvin_per_count must be > 0 and core_c >= segment_c")

    def celsius(self, frame: np.ndarray) -> np.ndarray:
        """Temperatures (°C, float32 HxW) of a radiometric frame."""
        f = np.asarray(frame)
        if f.ndim != 2 or f.size == 0:
            raise ValueError(f"radiometric frame: expected a non-empty HxW array, got {f.shape}")
        if f.dtype == np.uint16:
            return (f.astype(np.float32) * self.kelvin_per_count + self.offset_k - _KELVIN).astype(
                np.float32
            )
        if f.dtype in (np.float32, np.float64):
            t = f.astype(np.float32)
            return t - _KELVIN if self.float_unit == "kelvin" else t
        raise ValueError(f"radiometric frame: expected uint16 or float, got {f.dtype}")

    def segment_core(self, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fire mask (above ``segment_c``) and core mask (above ``core_c``); NaN is neither."""
        t = self.celsius(frame)
        with np.errstate(invalid="ignore"):
            return t > self.segment_c, t > self.core_c

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {
            "radiometric": np.array(
                [self.kelvin_per_count, self.offset_k, self.segment_c, self.core_c]
            ),
            "radiometric_float_unit": np.array(self.float_unit),
        }

    @classmethod
    def from_arrays(cls, arrays: object) -> RadiometricRule:
        if "radiometric" not in arrays:  # type: ignore[operator]
            return cls()
        k, off, seg, core = (float(v) for v in arrays["radiometric"])  # type: ignore[index]
        unit = str(arrays["radiometric_float_unit"])  # type: ignore[index]
        return cls(k, off, unit, seg, core)
