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

    def quality_floor(self, samples: int, *, z: float = 2.0, lowest: float = 1.0) -> int:
        """The lowest measured JPEG quality at which P_D and P_F are intact (paper §2.2, §6).

        Intact means within ``z`` standard errors of the best measured value: P_D no lower than
        the highest P_D, and P_F no higher than the lowest P_F, by more than ``z`` times the
        standard error of the difference of two binomial rates of ``samples`` trials each,
        :math:`\\sqrt{p_1(1-p_1)/n + p_2(1-p_2)/n}`. Qualities below ``lowest`` (e.g. the
        lowest quality the model was trained on) are never chosen. The virtual image channel
        never compresses below it.

        Examples
        --------
        >>> t = CharacterizationTable(
        ...     np.array([20.0, 40.0, 60.0, 80.0]),
        ...     np.array([0.80, 0.90, 0.93, 0.94]),
        ...     np.array([0.02, 0.01, 0.01, 0.01]),
        ... )
        >>> t.quality_floor(500)  # 0.90 is 4 points below 0.94: more than 2 s.e. (3.4)
        60
        >>> t.quality_floor(500, lowest=70)  # never below what the model was trained on
        80
        """
        if not (isinstance(samples, int) and samples > 0):
            raise ValueError(f"samples: expected a positive integer, got {samples!r}")
        if not (np.isfinite(z) and z >= 0):
            raise ValueError(f"z: expected a non-negative number, got {z!r}")
        n = float(samples)
        i_pd, i_pf = int(np.argmax(self.pd)), int(np.argmin(self.pf))

        def se(p: np.ndarray, best: float) -> np.ndarray:
            return np.sqrt(p * (1 - p) / n + best * (1 - best) / n)

        pd_ok = self.pd[i_pd] - self.pd <= z * se(self.pd, self.pd[i_pd]) + 1e-12
        pf_ok = self.pf - self.pf[i_pf] <= z * se(self.pf, self.pf[i_pf]) + 1e-12
        ok = pd_ok & pf_ok & (self.quality >= lowest)
        if not ok.any():  # nothing above ``lowest`` measured: the highest measured quality
            return int(np.ceil(max(self.quality[-1], lowest)))
        return int(np.ceil(self.quality[np.flatnonzero(ok)[0]]))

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
