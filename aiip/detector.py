"""The fire detector an AIIP node runs per frame: segment, correct, blobs, P_D / P_F (§3.1).

:class:`FireDetector` wraps a trained model (visual look-up table or infrared ANFIS threshold)
with its binary correction and minimum blob size, all stored in the model file, and answers the
characterized (P_D, P_F) at a frame's JPEG quality from the table stored with the model.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from aiip._checks import check_mask
from aiip._model_io import open_model
from aiip.binary import correct_and_confirm
from aiip.blobs import Blob, extract_blobs
from aiip.ir_threshold import IRThresholdModel
from aiip.visual_lut import VisualLUT

__all__ = ["DEFAULT_MODELS", "FireDetector", "default_model_path", "load_model"]

#: Shipped models, made by the ``comets train`` commands given in docs/segmentation.md: the
#: mission's visual and (fixed-gain, "intensity") infrared cameras, and "ir-agc" for thermal
#: cameras with automatic gain (8-bit frames read relative to each frame).
DEFAULT_MODELS = {"visual": "visual_lut.npz", "ir": "ir_anfis.npz", "ir-agc": "ir_agc.npz"}

Model = VisualLUT | IRThresholdModel


def default_model_path(name: str) -> Path:
    """Path of the shipped model ``name`` (a key of :data:`DEFAULT_MODELS`)."""
    if name not in DEFAULT_MODELS:
        raise ValueError(f"model: expected one of {sorted(DEFAULT_MODELS)}, got {name!r}")
    return Path(str(resources.files("aiip") / "models" / DEFAULT_MODELS[name]))


def load_model(path_or_sensor: str | os.PathLike) -> Model:
    """Load a model file, or a shipped one by name ("visual", "ir", "ir-agc")."""
    if isinstance(path_or_sensor, str) and path_or_sensor in DEFAULT_MODELS:
        path = default_model_path(path_or_sensor)
    else:
        path = Path(path_or_sensor)
    kind = str(open_model(path, None).get("kind", "?"))
    if kind == "visual_lut":
        return VisualLUT.load(path)
    if kind == "ir_anfis":
        return IRThresholdModel.load(path)
    raise ValueError(f"model file {str(path)!r}: unknown model kind {kind!r}")


@dataclass
class FireDetector:
    """Per-frame fire detection with a trained model (paper §3.1.1-3.1.3).

    Examples
    --------
    >>> import numpy as np
    >>> det = FireDetector.load("visual")  # the shipped model (or "ir", or a model path)
    >>> bool(det.mask(np.zeros((48, 64, 3), np.uint8)).any())  # a black image: no fire
    False
    >>> pd, pf = det.probabilities(60)  # characterized at JPEG quality 60
    >>> bool(0.0 <= pf < pd <= 1.0)
    True
    """

    model: Model
    #: Pixels to leave out (bool HxW, True = ignore), e.g. burned-in on-screen graphics: they
    #: are excluded from the IR histogram and can never be fire.
    ignore: np.ndarray | None = None

    @classmethod
    def load(
        cls, path_or_sensor: str | os.PathLike, *, ignore: np.ndarray | None = None
    ) -> FireDetector:
        return cls(load_model(path_or_sensor), ignore=ignore)

    @property
    def sensor(self) -> str:
        return self.model.sensor

    def mask(self, img: np.ndarray) -> np.ndarray:
        """Final fire mask: segmentation, binary correction, region confirmation (area, core)."""
        m = self.model
        if self.ignore is None:
            raw, core = m.segment_core(img)
        else:
            valid = ~check_mask(self.ignore, img.shape[:2], "ignore")
            raw, core = m.segment_core(img, valid)
            raw = raw & valid
            core = None if core is None else core & valid
        if core is not None and np.count_nonzero(core) < m.core_min:
            # no region can be confirmed (most frames of a mission): skip correction and labels
            return np.zeros(raw.shape, bool)
        return correct_and_confirm(
            raw,
            core,
            m.correction,
            min_area=m.min_area,
            core_min=m.core_min,
            # radiometric frames: a physical core level, no share of an 8-bit plateau
            core_share=getattr(m, "core_share", 0.0) if img.dtype == np.uint8 else 0.0,
        )

    def detect(self, img: np.ndarray) -> list[Blob]:
        """Fire blobs (centroid, pixel covariance C_o, area) of one frame, largest first."""
        return extract_blobs(self.mask(img))

    def probabilities(self, quality: float | None) -> tuple[float, float]:
        """Characterized (P_D, P_F) of this detector at JPEG ``quality`` (§3.1.3)."""
        table = self.model.characterization
        if table is None:
            raise ValueError("model has no characterization table: run `comets characterize` on it")
        return table.lookup(quality)

    def quality_floor(self, *, z: float = 2.0) -> int:
        """The JPEG quality below which this detector's P_D / P_F are no longer intact: what
        the virtual image channel never goes below (paper §2.2, §6;
        :meth:`aiip.characterization_table.CharacterizationTable.quality_floor`).

        Both figures come from the model file: the number of characterization frames
        (``meta["characterized_on"]``, e.g. "simulated, 600 frames, seed 1001") is the sample
        size behind each rate, and the lowest training quality (``meta["jpeg_qualities"]``)
        bounds the floor from below (the model was never trained under it).

        Examples
        --------
        >>> FireDetector.load("ir").quality_floor()  # IR: insensitive down to its training floor
        40
        """
        table = self.model.characterization
        if table is None:
            raise ValueError("model has no characterization table: run `comets characterize` on it")
        meta = getattr(self.model, "meta", {}) or {}
        trained = meta.get("jpeg_qualities") or [1]
        lowest = float(min(trained))
        found = re.search(r"(\d+) frames", str(meta.get("characterized_on", "")))
        if found is None:  # no sample size: the table's rates can't be compared; train floor
            return int(max(lowest, table.quality[0]))
        return table.quality_floor(int(found.group(1)), z=z, lowest=lowest)
