"""Input checks shared by the segmentation functions: clear errors at the edge, not in numpy."""

from __future__ import annotations

import numpy as np


def check_rgb(img: object, name: str = "img") -> np.ndarray:
    """Return ``img`` if it is a non-empty uint8 HxWx3 RGB array, else raise ``ValueError``."""
    if not isinstance(img, np.ndarray):
        raise ValueError(
            f"{name}: expected a numpy uint8 HxWx3 RGB image, got {type(img).__name__}"
        )
    if img.ndim != 3 or img.shape[2] != 3 or img.shape[0] == 0 or img.shape[1] == 0:
        raise ValueError(f"{name}: expected shape HxWx3 (RGB), got {img.shape}")
    if img.dtype != np.uint8:
        raise ValueError(f"{name}: expected dtype uint8, got {img.dtype}")
    return img


def check_gray(img: object, name: str = "img") -> np.ndarray:
    """Return ``img`` if it is a non-empty uint8 HxW grey (infrared) array, else raise."""
    if not isinstance(img, np.ndarray):
        raise ValueError(
            f"{name}: expected a numpy uint8 HxW infrared image, got {type(img).__name__}"
        )
    if img.ndim != 2 or img.shape[0] == 0 or img.shape[1] == 0:
        raise ValueError(f"{name}: expected shape HxW (single-channel infrared), got {img.shape}")
    if img.dtype != np.uint8:
        raise ValueError(f"{name}: expected dtype uint8, got {img.dtype}")
    return img


def check_mask(
    mask: object, shape: tuple[int, ...] | None = None, name: str = "mask"
) -> np.ndarray:
    """Return ``mask`` as a bool HxW array (non-zero = fire), checking its shape."""
    if not isinstance(mask, np.ndarray):
        raise ValueError(f"{name}: expected a numpy HxW array, got {type(mask).__name__}")
    if mask.ndim != 2 or mask.size == 0:
        raise ValueError(f"{name}: expected a non-empty 2-D array, got shape {mask.shape}")
    if shape is not None and mask.shape != tuple(shape[:2]):
        raise ValueError(
            f"{name}: shape {mask.shape} does not match the image's {tuple(shape[:2])}"
        )
    if mask.dtype == bool:
        return mask
    if not (np.issubdtype(mask.dtype, np.integer) or np.issubdtype(mask.dtype, np.floating)):
        raise ValueError(f"{name}: expected a bool or numeric array, got dtype {mask.dtype}")
    return mask != 0
