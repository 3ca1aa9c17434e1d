"""``comets bench segmentation``: per-frame cost of fire segmentation (paper §3.1).

Each row is the per-frame time of the shipped detector (segmentation + binary correction +
region confirmation; ``FireDetector.mask``) as a ratio to ``cv2.cvtColor(frame,
COLOR_BGR2HSV)`` on a colour frame of the same size, measured in the same run: a memory-bound
per-pixel pass close to what the hardware allows (PEERS.md). Frames are simulated mission
frames with fire and distractors, JPEG at the channel's floor.
"""

from __future__ import annotations

import cv2
import numpy as np

from benchmarks.harness import Row, time_per_call


def _frames(sensor: str, size: tuple[int, int]) -> np.ndarray:
    from uav_sim.appearance import JPEG_QUALITY_FLOOR
    from uav_sim.imagesets import make_set

    images, masks = make_set(
        8, sensor, seed=7, jpeg_quality=JPEG_QUALITY_FLOOR, size=size, fire_prob=1.0
    )
    return images[int(np.argmax([m.sum() for m in masks]))]


def _paired(fn, ref, min_time: float, rounds: int = 3) -> tuple[float, float]:
    """Best of ``rounds`` interleaved timings of ``fn`` and its reference: the machine is shared,
    and interleaving keeps a load burst from landing on one side only."""
    a, b = [], []
    for _ in range(rounds):
        a.append(time_per_call(fn, min_time=min_time))
        b.append(time_per_call(ref, min_time=min_time))
    return min(a), min(b)


def run(quick: bool) -> list[Row]:
    from aiip.detector import FireDetector
    from aiip.visual_lut import train_visual_lut
    from uav_sim.imagesets import make_set

    min_time = 0.1 if quick else 0.5
    rows = []
    detectors = {s: FireDetector.load(s) for s in ("visual", "ir")}
    for h, w in ((240, 320), (480, 640)):
        colour = _frames("visual", (h, w))
        grey = _frames("ir", (h, w))

        def ref(c=colour):
            return cv2.cvtColor(c, cv2.COLOR_BGR2HSV)

        base = f"cvtColor BGR2HSV {w}x{h}"
        for sensor, frame in (("visual", colour), ("ir", grey)):
            det = detectors[sensor]
            t, r = _paired(lambda d=det, f=frame: d.mask(f), ref, min_time)
            rows.append(
                Row.compare(
                    f"{sensor} segmentation {w}x{h} ms vs cvtColor", 1e3 * t, "ms", base, 1e3 * r
                )
            )
        t, ref_t = _paired(
            lambda d=detectors["visual"], f=colour: d.model.segment(f), ref, min_time
        )
        rows.append(
            Row.compare(
                f"visual LUT lookup only {w}x{h} ms vs cvtColor", 1e3 * t, "ms", base, 1e3 * ref_t
            )
        )
    # training: the paper's Gaussian add/subtract histogram over a few million pixels
    n = 20 if quick else 60
    images, masks = make_set(n, "visual", seed=3, jpeg_quality=40)
    mpx = n * 240 * 320 / 1e6

    def hist() -> None:
        for img in images:
            cv2.calcHist([img], [0, 1, 2], None, [32, 32, 32], [0, 256] * 3)

    t_train = time_per_call(
        lambda: train_visual_lut(images, masks, core_min=0), min_time=0.0, repeat=1
    )
    t_hist = time_per_call(hist, min_time=0.0, repeat=3)
    rows.append(
        Row.compare(
            f"visual LUT training s per {mpx:.1f} Mpx vs calcHist",
            t_train,
            "s",
            "cv2.calcHist 32^3 same pixels",
            t_hist,
        )
    )
    return rows
