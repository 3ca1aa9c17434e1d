"""A camera frame cut, scaled and JPEG-compressed to fit a byte budget (paper §2.2).

The virtual image channel (:mod:`uav_sim.image_channel`) decides how many bytes a frame may
take; :func:`encode_to_budget` tries its rungs (quality, scale, centre crop) and keeps the best
one that fits. A cut or scaled frame carries its own intrinsics (:func:`reframe_camera`), so
the AIIP geolocates its pixels exactly as it would the full frame's (§3.2).

Pixel centres are at integer coordinates (OpenCV, :func:`comets_core.frames.pinhole_K`): a crop
starting at column ``x0`` shifts ``cx`` by ``-x0``; a resize by ``s`` maps ``u`` to
``(u + 0.5)·s - 0.5`` (what ``cv2.resize`` samples), so ``f' = s·f`` and
``c' = (c + 0.5)·s - 0.5``. Distortion acts on normalized coordinates and is unchanged.

Examples
--------
>>> import numpy as np
>>> from uav_sim.image_channel import Rung
>>> from uav_sim.vehicles import vehicle_model
>>> info = vehicle_model("heliv").camera("ir").info
>>> half = reframe_camera(info, Rung(40, scale=0.5))
>>> (half.width, half.height), float(half.K[0, 0] / info.K[0, 0])
((160, 120), 0.5)
>>> import cv2
>>> noise = np.random.default_rng(0).integers(0, 255, (240, 320), np.uint8)
>>> img = cv2.GaussianBlur(noise, (0, 0), 3)  # about 5 kB at quality 75, 3 kB at 40
>>> enc = encode_to_budget(img, info, (Rung(75), Rung(40), Rung(40, 0.5)), budget=2000)
>>> enc.nbytes <= 2000, enc.rung, (enc.camera.width, enc.camera.height)
(True, Rung(quality=40, scale=0.5, crop=1.0), (160, 120))
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import cv2
import numpy as np

from comets_core.messages import CameraInfo
from uav_sim.image_channel import Rung
from uav_sim.render import encode_jpeg

__all__ = ["Encoded", "encode_to_budget", "reframe_camera", "reframe_image"]


def _window(width: int, height: int, rung: Rung) -> tuple[int, int, int, int, int, int]:
    """``(x0, y0, w, h, out_w, out_h)``: the centred crop and the size it is scaled to."""
    w = max(1, int(round(width * rung.crop)))
    h = max(1, int(round(height * rung.crop)))
    x0, y0 = (width - w) // 2, (height - h) // 2
    return x0, y0, w, h, max(1, int(round(w * rung.scale))), max(1, int(round(h * rung.scale)))


def reframe_camera(info: CameraInfo, rung: Rung) -> CameraInfo:
    """The intrinsics of ``info``'s image cut to ``rung.crop`` (centred) and scaled by
    ``rung.scale`` (module docstring); mounting and distortion unchanged."""
    x0, y0, w, h, ow, oh = _window(info.width, info.height, rung)
    sx, sy = ow / w, oh / h
    K = np.asarray(info.K, np.float64).copy()
    K[0, 0], K[0, 1], K[1, 1] = K[0, 0] * sx, K[0, 1] * sx, K[1, 1] * sy
    K[0, 2] = (K[0, 2] - x0 + 0.5) * sx - 0.5
    K[1, 2] = (K[1, 2] - y0 + 0.5) * sy - 0.5
    return replace(info, width=ow, height=oh, K=K)


def reframe_image(image: np.ndarray, rung: Rung, *, nearest: bool = False) -> np.ndarray:
    """``image`` cut and scaled as :func:`reframe_camera` says (area averaging, or nearest
    neighbour for masks)."""
    height, width = image.shape[:2]
    x0, y0, w, h, ow, oh = _window(width, height, rung)
    out = image[y0 : y0 + h, x0 : x0 + w]
    if (ow, oh) != (w, h):
        interp = cv2.INTER_NEAREST if nearest else cv2.INTER_AREA
        out = cv2.resize(np.ascontiguousarray(out), (ow, oh), interpolation=interp)
    return np.ascontiguousarray(out)


@dataclass(frozen=True)
class Encoded:
    """A frame as the channel sends it: JPEG bytes, the rung used, its intrinsics, and
    whether it fits the budget (the cheapest rung is sent anyway when nothing fits)."""

    jpeg: bytes
    rung: Rung
    camera: CameraInfo
    fits: bool

    @property
    def nbytes(self) -> int:
        return len(self.jpeg)


def encode_to_budget(
    image: np.ndarray, info: CameraInfo, rungs: tuple[Rung, ...], budget: float
) -> Encoded:
    """The best of ``rungs`` (ordered best first, sizes decreasing) whose JPEG fits
    ``budget`` bytes, found by bisection (a few encodes of a small frame); the last rung when
    none does. ``budget`` ``inf``: the first rung, one encode."""
    if not rungs:
        raise ValueError("rungs: expected at least one")
    if not (budget > 0 or math.isinf(budget)):
        raise ValueError(f"budget: expected a positive number of bytes, got {budget!r}")
    cache: dict[int, bytes] = {}

    def size(i: int) -> int:
        if i not in cache:
            cache[i] = encode_jpeg(reframe_image(image, rungs[i]), rungs[i].quality)
        return len(cache[i])

    if math.isinf(budget) or size(0) <= budget:
        i, fits = 0, True
    elif size(len(rungs) - 1) > budget:
        i, fits = len(rungs) - 1, False
    else:  # rung lo does not fit, rung hi does: bisect to the first that fits
        lo, hi = 0, len(rungs) - 1
        while hi - lo > 1:
            mid = (lo + hi) // 2
            lo, hi = (lo, mid) if size(mid) <= budget else (mid, hi)
        i, fits = hi, True
    size(i)
    return Encoded(cache[i], rungs[i], reframe_camera(info, rungs[i]), fits)
