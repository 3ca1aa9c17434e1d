"""AIIP: application-independent image processing (paper §3), one instance per camera.

The names below are the package's public surface, loaded on first use (``lazy_loader``, as
scikit-image does): ANFIS (§3.1.2), the binary correction (§3.1), blobs (§3.1, §3.2), the
characterization (§3.1.3), the fire detector (§3.1), the IR threshold model (§3.1.2), the
unscented transform (§3.2) and the visual look-up table (§3.1.1).
"""

import lazy_loader as lazy

__getattr__, __dir__, __all__ = lazy.attach(
    __name__,
    submod_attrs={
        "anfis": ["ANFIS"],
        "binary": ["Correction", "binary_correction"],
        "blobs": ["Blob", "extract_blobs"],
        "characterize": ["characterize"],
        "detector": ["FireDetector"],
        "ir_threshold": ["IRThresholdModel"],
        "unscented": ["unscented_transform"],
        "visual_lut": ["VisualLUT"],
    },
)
