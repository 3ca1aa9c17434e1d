"""MP4 videos that browsers play: H.264 (yuv420p) through PyAV.

PyAV (``av`` on PyPI) ships FFmpeg with libx264 in its wheels, so no system ffmpeg is needed,
and H.264 in MP4 with ``yuv420p`` and the index at the front (``faststart``) is what every
browser's ``<video>`` plays; OpenCV's ``mp4v`` (MPEG-4 part 2) is not.
"""

from __future__ import annotations

from collections.abc import Sequence
from fractions import Fraction
from pathlib import Path
from typing import Any

import av
import numpy as np


class H264Writer:
    """An H.264 MP4 written one frame at a time, so that a long mission's video never sits in
    memory. The file is opened at the first frame, whose size (cropped to even) the others are
    resized to; :meth:`close` finishes it. Frames are ``uint8`` H×W×3, BGR unless
    ``bgr=False``; grey H×W also.

    Examples
    --------
    >>> import tempfile, os
    >>> video = H264Writer(os.path.join(tempfile.mkdtemp(), "v.mp4"))
    >>> for _ in range(3):
    ...     video.add(np.zeros((32, 48, 3), np.uint8))
    >>> video.close().stat().st_size > 0, video.frames
    (True, 3)
    """

    def __init__(self, path: str | Path, *, fps: float = 2.0, bgr: bool = True) -> None:
        self.path = Path(path)
        self.fps = fps
        self.bgr = bgr
        self.frames = 0
        self._box: Any = None
        self._stream: Any = None
        self._size = (0, 0)

    def _open(self, first: np.ndarray) -> None:
        h, w = first.shape[:2]
        h, w = h - h % 2, w - w % 2
        if h < 2 or w < 2:
            raise ValueError(f"write_h264: frames too small ({first.shape})")
        rate = Fraction(self.fps).limit_denominator(1000)
        self._box = av.open(
            str(self.path), mode="w", format="mp4", options={"movflags": "+faststart"}
        )
        stream = self._box.add_stream("libx264", rate=rate)
        stream.width, stream.height = w, h
        stream.pix_fmt = "yuv420p"
        stream.options = {"profile": "high", "preset": "medium", "crf": "23"}
        self._stream, self._size = stream, (h, w)

    def add(self, frame: np.ndarray) -> None:
        """Encode one more frame."""
        import cv2

        img = np.asarray(frame, dtype=np.uint8)
        if self._box is None:
            self._open(img)
        if img.ndim == 2:
            img = np.repeat(img[:, :, None], 3, axis=2)
        elif self.bgr:
            img = img[:, :, ::-1]
        if img.shape[:2] != self._size:
            img = cv2.resize(img, self._size[::-1], interpolation=cv2.INTER_AREA)
        picture = av.VideoFrame.from_ndarray(np.ascontiguousarray(img), format="rgb24")
        for packet in self._stream.encode(picture):
            self._box.mux(packet)
        self.frames += 1

    def close(self) -> Path | None:
        """Finish the file: its path, or ``None`` if no frame came (no file is written)."""
        if self._box is None:
            return None
        try:
            for packet in self._stream.encode():
                self._box.mux(packet)
        finally:
            self._box.close()
            self._box = None
        return self.path


def write_h264(
    path: str | Path, frames: Sequence[np.ndarray], *, fps: float = 2.0, bgr: bool = True
) -> Path:
    """Write ``frames`` (``uint8`` H×W×3, BGR unless ``bgr=False``; grey H×W also) as H.264 MP4.

    Frames of another size than the first are resized to it; odd sizes are cropped to even
    (yuv420p needs even width and height). :class:`H264Writer` writes them one at a time.

    Examples
    --------
    >>> import tempfile, os
    >>> black = [np.zeros((32, 48, 3), np.uint8)] * 3
    >>> p = write_h264(os.path.join(tempfile.mkdtemp(), "v.mp4"), black)
    >>> p.stat().st_size > 0
    True
    """
    if not frames:
        raise ValueError("write_h264: no frames")
    video = H264Writer(path, fps=fps, bgr=bgr)
    for frame in frames:
        video.add(frame)
    return video.close()
