"""The one check of image/mask pairs, used wherever parallel lists of them are handed over.

Training sets, characterization sets and simulated sets pass images and their ground-truth masks
as two lists; a mask that belongs to another image (lists built in different orders) is the
silent failure this guards against: every mask must have its own image's height and width, and
the counts must agree. (Pairs are built by construction in :mod:`aiip.labelled`; this is the
check at every hand-over.)
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["check_pairs", "image_shape"]


def image_shape(image: np.ndarray) -> tuple[int, int]:
    """(rows, columns) of an HxW or HxWxC image array; ``ValueError`` for anything else."""
    if not isinstance(image, np.ndarray) or image.ndim not in (2, 3) or image.size == 0:
        shape = getattr(image, "shape", type(image).__name__)
        raise ValueError(f"expected an HxW or HxWx3 image array, got {shape}")
    return int(image.shape[0]), int(image.shape[1])


def check_pairs(
    images: Sequence[np.ndarray],
    masks: Sequence[np.ndarray],
    names: Sequence[str] | None = None,
) -> None:
    """Raise ``ValueError`` unless ``images`` and ``masks`` have equal non-zero counts and every
    mask has its image's height and width (the message names the first bad pair).

    Examples
    --------
    >>> check_pairs([np.zeros((4, 6))], [np.zeros((4, 6), bool)])
    >>> check_pairs([np.zeros((4, 6))], [np.zeros((6, 4), bool)], ["a"])
    Traceback (most recent call last):
    ValueError: a: mask shape (6, 4) does not match the image's (4, 6)
    """
    if len(images) != len(masks) or not images:
        raise ValueError(
            f"images/masks: expected equal non-zero counts, got {len(images)}/{len(masks)}"
        )
    if names is not None and len(names) != len(images):
        raise ValueError(f"names: {len(names)} for {len(images)} images")
    for k, (img, m) in enumerate(zip(images, masks, strict=True)):
        label = names[k] if names is not None else f"pair {k}"
        shape = image_shape(img)
        mshape = getattr(m, "shape", None)
        if mshape is None or len(mshape) != 2 or tuple(mshape) != shape:
            raise ValueError(f"{label}: mask shape {mshape} does not match the image's {shape}")
