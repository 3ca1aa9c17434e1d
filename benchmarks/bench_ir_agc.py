"""IR segmentation on 8-bit AGC thermal frames (simulated): rows of ``comets bench segmentation``.

No real 8-bit thermal frames with fire exist in the shared data (its one thermal video has no
fire), so the frames are simulated (:mod:`uav_sim.agc`): every frame through a random AGC of the
detector signal over the full 8-bit range, JPEG at the channel's floor. Counted per set:

* fire frames in which a detected region touches the fire ("detected"), and their share;
* false blobs: detected regions touching no fire, over all frames;
* false confirmations on fire-free frames (frames with any detection), with the AGC stretching
  the warmest benign object (roofs, rocks) to 255 in a third of them.

Rows compare the shipped (relative) model with Otsu, with "the hottest 0.5 % of pixels" and with
a fixed-gain (absolute, "3 pixels >= a trained grey level") model trained on the same simulated
frames without AGC, all in the same run on the same frames.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from benchmarks.harness import Row

__all__ = ["AgcCounts", "agc_counts", "agc_frames", "rows"]


@dataclass(frozen=True)
class AgcCounts:
    """Frame-level counts of one detector on one set (see module notes)."""

    fire_frames: int
    detected: int
    false_blobs: int
    false_frames: int
    frames: int

    @property
    def detection_rate(self) -> float:
        return self.detected / self.fire_frames if self.fire_frames else float("nan")


def agc_counts(
    images: Sequence[np.ndarray],
    masks: Sequence[np.ndarray],
    detect: Callable[[np.ndarray], np.ndarray],
) -> AgcCounts:
    """Count, over frames, detections touching the fire, false blobs and frames with one."""
    fire_frames = detected = false_blobs = false_frames = 0
    for img, truth in zip(images, masks, strict=True):
        out = np.ascontiguousarray(detect(img)).view(np.uint8)
        n, lab = cv2.connectedComponents(out, connectivity=8)
        hit = np.unique(lab[truth & (lab > 0)])
        n_false = (n - 1) - hit.size
        fire_frames += bool(truth.any())
        detected += bool(hit.size)
        false_blobs += n_false
        false_frames += n_false > 0
    return AgcCounts(fire_frames, detected, false_blobs, false_frames, len(images))


def agc_frames(
    n: int, *, seed: int, fire_prob: float = 1.0, agc: str = "signal"
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """``n`` simulated AGC frames (JPEG at the channel floor) with their fire masks."""
    from uav_sim.appearance import JPEG_QUALITY_FLOOR
    from uav_sim.imagesets import make_set

    return make_set(
        n, "ir", seed=seed, jpeg_quality=JPEG_QUALITY_FLOOR, agc=agc, fire_prob=fire_prob
    )


def rows(quick: bool) -> list[Row]:
    from aiip.baselines import baseline_detectors
    from aiip.detector import FireDetector
    from aiip.ir_threshold import train_ir_threshold
    from uav_sim.imagesets import make_set

    n = 60 if quick else 300
    fire = agc_frames(n, seed=4242)
    free = agc_frames(n, seed=4243, fire_prob=0.0)
    shipped = FireDetector.load("ir")
    m = shipped.model
    # the previous recipe: fixed-gain frames, absolute level (3 pixels >= a trained grey level)
    t_images, t_masks = make_set(400 if quick else 1200, "ir", seed=1, jpeg_quality=[40, 60, 80])
    fixed = FireDetector(train_ir_threshold(t_images, t_masks, mode="absolute", seed=0))
    base = baseline_detectors("ir", m.correction, m.min_area)
    ours_f, ours_n = agc_counts(*fire, shipped.mask), agc_counts(*free, shipped.mask)
    out = []
    for name, det in (*base.items(), ("fixed-gain model (3 px >= grey level)", fixed.mask)):
        cf, cn = agc_counts(*fire, det), agc_counts(*free, det)
        tag = f"{name}, same {n}+{n} AGC frames"
        out.append(
            Row.compare(
                "ir AGC fire frames detected (share)",
                ours_f.detection_rate,
                "share",
                tag,
                cf.detection_rate,
            )
        )
        out.append(
            Row.compare(
                "ir AGC false blobs per frame (fire + fire-free frames)",
                (ours_f.false_blobs + ours_n.false_blobs) / (2 * n),
                "blobs",
                tag,
                (cf.false_blobs + cn.false_blobs) / (2 * n),
            )
        )
        out.append(
            Row.compare(
                "ir AGC false confirmations on fire-free frames (share)",
                ours_n.false_frames / n,
                "share",
                tag,
                cn.false_frames / n,
            )
        )
    return out
