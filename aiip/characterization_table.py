"""P_D / P_F of one detector against JPEG quality, stored with its model (paper §3.1.3, §6)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["CharacterizationTable"]


@dataclass(frozen=True)
class CharacterizationTable:
    """Measured P_D and P_F of a detector at several JPEG qualities (ascending).

    What AIIP attaches to its measures and DACLE uses (paper §3.1.3, §4): :meth:`lookup` gives
    the pair for the quality a frame was compressed with, interpolated linearly between measured
    qualities and held constant outside them (``quality=None`` means uncompressed: the highest).
    """

    quality: np.ndarray
    pd: np.ndarray
    pf: np.ndarray

    def __post_init__(self) -> None:
        q = np.asarray(self.quality, np.float64)
        pd = np.asarray(self.pd, np.float64)
        pf = np.asarray(self.pf, np.float64)
        if q.ndim != 1 or q.size == 0 or pd.shape != q.shape or pf.shape != q.shape:
            raise ValueError("CharacterizationTable: quality, pd and pf must be equal-length 1-D")
        if np.any(np.diff(q) <= 0):
            raise ValueError("CharacterizationTable.quality: must be strictly increasing")
        if not (np.all((pd >= 0) & (pd <= 1)) and np.all((pf >= 0) & (pf <= 1))):
            raise ValueError("CharacterizationTable: pd and pf must lie in [0, 1]")
        object.__setattr__(self, "quality", q)
        object.__setattr__(self, "pd", pd)
        object.__setattr__(self, "pf", pf)

    def lookup(self, quality: float | None) -> tuple[float, float]:
        """(P_D, P_F) at JPEG ``quality`` (1..100, or None for an uncompressed frame)."""
        if quality is None:
            return float(self.pd[-1]), float(self.pf[-1])
        q = float(quality)
        if not np.isfinite(q) or not 1 <= q <= 100:
            raise ValueError(f"quality: expected 1..100 or None, got {quality!r}")
        return float(np.interp(q, self.quality, self.pd)), float(
            np.interp(q, self.quality, self.pf)
        )

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {"char_quality": self.quality, "char_pd": self.pd, "char_pf": self.pf}

    @classmethod
    def from_arrays(cls, arrays: object) -> CharacterizationTable | None:
        """The table stored in ``arrays`` (an npz), or None when the model has none yet."""
        if "char_quality" not in arrays:  # type: ignore[operator]
            return None
        a = arrays  # type: ignore[assignment]
        return cls(
            np.asarray(a["char_quality"]), np.asarray(a["char_pd"]), np.asarray(a["char_pf"])
        )
