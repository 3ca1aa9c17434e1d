"""Read a folder of labelled images for ``comets train`` / ``comets characterize``.

Layout (``NAME`` pairs an image with its ground truth, never the position in a listing)::

    DIR/images/NAME.png|jpg|jpeg|tif|tiff
    DIR/masks/NAME.png        pixel masks, non-zero = fire          (either this)
    DIR/labels/NAME.txt       YOLO boxes "class cx cy w h", normalized (or this)

With ``labels/``, an image without a ``.txt`` is a background image (the YOLO convention). Visual
images are read as RGB uint8; infrared ones as grey uint8 (8-bit AGC frames) or, for 16-bit /
float TIFF, unchanged (radiometric frames: see :mod:`aiip.radiometric`).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from aiip.labelled import LabelledImage, parse_yolo

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff")


def _read_image(path: Path, sensor: str) -> np.ndarray:
    if sensor == "visual":
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if img is None:
            raise ValueError(f"{path.name}: not a readable image")
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ValueError(f"{path.name}: not a readable image")
    if img.ndim == 3:  # an infrared frame saved as colour: its grey levels
        if img.dtype != np.uint8:
            raise ValueError(f"{path.name}: a multi-channel {img.dtype} image is not an IR frame")
        img = cv2.cvtColor(img[..., :3], cv2.COLOR_BGR2GRAY)
    if img.dtype not in (np.uint8, np.uint16, np.float32, np.float64):
        raise ValueError(f"{path.name}: unsupported pixel type {img.dtype}")
    return img


def load_labelled(folder: Path, sensor: str) -> list[LabelledImage]:
    """Every image of ``folder/images`` with its own mask or YOLO boxes, sorted by name.

    Raises ``ValueError`` with one line naming the file for a missing folder, a missing mask,
    an unreadable file, malformed labels or a mask of another size than its image.
    """
    img_dir = folder / "images"
    mask_dir, label_dir = folder / "masks", folder / "labels"
    if not img_dir.is_dir() or not (mask_dir.is_dir() or label_dir.is_dir()):
        raise ValueError(f"{folder}: expected sub-folders images/ and masks/ (or labels/)")
    files = sorted(f for f in img_dir.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise ValueError(f"{img_dir}: no .png/.jpg/.tif images")
    stems = [f.stem for f in files]
    dup = sorted({s for s in stems if stems.count(s) > 1})
    if dup:
        raise ValueError(f"{img_dir}: several images named {dup[0]!r} (pairs go by name)")
    items = []
    for f in files:
        image = _read_image(f, sensor)
        mask = boxes = None
        if mask_dir.is_dir():
            mpath = mask_dir / (f.stem + ".png")
            if not mpath.is_file():
                raise ValueError(f"{f.name}: no mask {mpath}")
            m = cv2.imread(str(mpath), cv2.IMREAD_GRAYSCALE)
            if m is None:
                raise ValueError(f"{mpath}: not a readable mask image")
            if m.shape != image.shape[:2]:
                raise ValueError(
                    f"{mpath}: mask size {m.shape} differs from image {image.shape[:2]}"
                )
            mask = m > 0
        if label_dir.is_dir():
            lpath = label_dir / (f.stem + ".txt")
            text = lpath.read_text(encoding="utf-8", errors="replace") if lpath.is_file() else ""
            boxes = parse_yolo(text, str(lpath))
        items.append(LabelledImage(f.stem, image, mask, boxes, meta={"path": str(f)}))
    return items
