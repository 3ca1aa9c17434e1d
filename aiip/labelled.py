"""Labelled images: an image and its own ground truth, paired by construction (paper §3.1.3).

Training and characterization need each image with *its* mask (or boxes). Pairing two parallel
lists by position breaks as soon as one list is reordered or expanded (JPEG copies of each image
appended in another order than their masks): with images of one size it silently trains on the
wrong masks. Here a :class:`LabelledImage` holds the image, its mask and/or YOLO boxes and the
name of the source it came from; copies (:func:`with_jpeg_copies`) are made from the pair, so a
copy cannot get another image's mask. :func:`check_pairs` is the one check every place that
still receives parallel lists runs (training, ``comets characterize``, the simulated sets).

YOLO boxes (``labels/NAME.txt``, one ``class cx cy w h`` line per object, normalized to the image
size) are parsed by :func:`parse_yolo`; :func:`boxes_mask` rasterizes the fire boxes.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from comets_core.pairs import check_pairs, image_shape

__all__ = [
    "LabelledImage",
    "boxes_mask",
    "box_pixels",
    "check_pairs",
    "parse_yolo",
    "with_jpeg_copies",
]


@dataclass(frozen=True)
class LabelledImage:
    """One image with its own ground truth.

    Attributes
    ----------
    name : str
        Name of the source image (file stem); copies keep it.
    image : numpy.ndarray
        RGB uint8 HxWx3, grey uint8 HxW (8-bit infrared), or uint16 / float HxW (radiometric).
    mask : bool HxW or None
        Pixel ground truth (True = fire).
    boxes : (N, 5) float or None
        YOLO boxes ``class, cx, cy, w, h`` (centre and size normalized to the image).
    variant : str
        ``"original"`` or how the copy was made (``"jpeg40"``).
    """

    name: str
    image: np.ndarray
    mask: np.ndarray | None = None
    boxes: np.ndarray | None = None
    variant: str = "original"
    meta: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        shape = image_shape(self.image)
        if self.mask is None and self.boxes is None:
            raise ValueError(f"{self.name}: needs a mask or boxes")
        if self.mask is not None:
            m = np.asarray(self.mask)
            if m.shape != shape:
                raise ValueError(
                    f"{self.name}: mask shape {m.shape} does not match the image's {shape}"
                )
            object.__setattr__(self, "mask", m if m.dtype == bool else m != 0)
        if self.boxes is not None:
            b = np.asarray(self.boxes, np.float64).reshape(-1, 5)
            object.__setattr__(self, "boxes", b)

    @property
    def shape(self) -> tuple[int, int]:
        return image_shape(self.image)

    def truth(self, fire_classes: Sequence[int] = (0,)) -> np.ndarray:
        """The pixel mask, or the fire boxes rasterized when there is no mask."""
        if self.mask is not None:
            return self.mask
        return boxes_mask(self.boxes, self.shape, fire_classes)


def with_jpeg_copies(
    items: Sequence[LabelledImage],
    qualities: Sequence[int],
    compress: Callable[[np.ndarray, int], np.ndarray],
) -> list[LabelledImage]:
    """Every item followed by its copies recompressed at each quality; each copy is made from its
    own item, so it carries that item's mask and boxes (never another image's)."""
    out: list[LabelledImage] = []
    for it in items:
        out.append(it)
        for q in qualities:
            out.append(
                LabelledImage(it.name, compress(it.image, int(q)), it.mask, it.boxes, f"jpeg{q}")
            )
    return out


def parse_yolo(text: str, source: str = "labels") -> np.ndarray:
    """YOLO label text (lines ``class cx cy w h``, normalized) as an (N, 5) float array.

    Blank lines are skipped; anything else malformed raises ``ValueError`` naming the line.
    """
    rows = []
    for k, line in enumerate(text.splitlines(), 1):
        parts = line.split()
        if not parts:
            continue
        if len(parts) != 5:
            raise ValueError(f"{source}:{k}: expected 'class cx cy w h', got {line.strip()!r}")
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            raise ValueError(f"{source}:{k}: not numbers: {line.strip()!r}") from None
        cls = vals[0]
        where = f"{source}:{k}"
        if not np.all(np.isfinite(vals)) or cls < 0 or cls != int(cls):
            raise ValueError(f"{where}: class must be a non-negative integer: {line.strip()!r}")
        cx, cy, w, h = vals[1:]
        if not (0 <= cx <= 1 and 0 <= cy <= 1 and 0 < w <= 1 and 0 < h <= 1):
            raise ValueError(f"{where}: box values must be normalized to 0..1: {line.strip()!r}")
        rows.append(vals)
    return np.array(rows, np.float64).reshape(-1, 5)


def box_pixels(boxes: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Integer pixel boxes ``(x0, y0, x1, y1)`` (exclusive ends, clipped) of YOLO boxes."""
    h, w = shape
    b = np.asarray(boxes, np.float64).reshape(-1, 5)
    x0 = np.floor((b[:, 1] - b[:, 3] / 2) * w)
    x1 = np.ceil((b[:, 1] + b[:, 3] / 2) * w)
    y0 = np.floor((b[:, 2] - b[:, 4] / 2) * h)
    y1 = np.ceil((b[:, 2] + b[:, 4] / 2) * h)
    out = np.stack([x0, y0, x1, y1], axis=1)
    out = np.clip(out, 0, [w, h, w, h]).astype(np.int64)
    return out


def boxes_mask(
    boxes: np.ndarray | None, shape: tuple[int, int], classes: Sequence[int] = (0,)
) -> np.ndarray:
    """Bool HxW mask of the boxes whose class is in ``classes``."""
    out = np.zeros(shape, np.uint8)
    if boxes is None or len(boxes) == 0:
        return out.view(bool)
    b = np.asarray(boxes, np.float64).reshape(-1, 5)
    sel = np.isin(b[:, 0].astype(int), list(classes))
    for x0, y0, x1, y1 in box_pixels(b[sel], shape):  # one rectangle per labelled object
        cv2.rectangle(out, (int(x0), int(y0)), (int(x1) - 1, int(y1) - 1), 1, -1)
    return out.view(bool)
