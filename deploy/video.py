"""MP4 videos that browsers play: H.264 (yuv420p) through PyAV.

PyAV (``av`` on PyPI) ships FFmpeg with libx264 in its wheels, so no system ffmpeg is needed,
and H.264 in MP4 with ``yuv420p`` and the index at the front (``faststart``) is what every
browser's ``<video>`` plays; OpenCV's ``mp4v`` (MPEG-4 part 2) is not.
"""

from __future__ import annotations

from collections.abc import Sequence
from fractions import Fraction
from pathlib import Path

import av
import numpy as np


def write_h264(
    path: str | Path, frames: Sequence[np.ndarray], *, fps: float = 2.0, bgr: bool = True
) -> Path:
    """Write ``frames`` (``uint8`` H×W×3, BGR unless ``bgr=False``; grey H×W also) as H.264 MP4.

    Frames of another size than the first are resized to it; odd sizes are cropped to even
    (yuv420p needs even width and height).

    Examples
    --------
    >>> import tempfile, os
    >>> black = [np.zeros((32, 48, 3), np.uint8)] * 3
    >>> p = write_h264(os.path.join(tempfile.mkdtemp(), "v.mp4"), black)
    >>> p.stat().st_size > 0
    True
    """
    import cv2

    path = Path(path)
    if not frames:
        raise ValueError("write_h264: no frames")
    first = np.asarray(frames[0])
    h, w = first.shape[:2]
    h, w = h - h % 2, w - w % 2
    if h < 2 or w < 2:
        raise ValueError(f"write_h264: frames too small ({first.shape})")
    rate = Fraction(fps).limit_denominator(1000)
    with av.open(str(path), mode="w", format="mp4", options={"movflags": "+faststart"}) as box:
        stream = box.add_stream("libx264", rate=rate)
        stream.width, stream.height = w, h
        stream.pix_fmt = "yuv420p"
        stream.options = {"profile": "high", "preset": "medium", "crf": "23"}
        for frame in frames:
            img = np.asarray(frame, dtype=np.uint8)
            if img.ndim == 2:
                img = np.repeat(img[:, :, None], 3, axis=2)
            elif bgr:
                img = img[:, :, ::-1]
            if img.shape[:2] != (h, w):
                img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
            picture = av.VideoFrame.from_ndarray(np.ascontiguousarray(img), format="rgb24")
            for packet in stream.encode(picture):
                box.mux(packet)
        for packet in stream.encode():
            box.mux(packet)
    return path
