"""``comets bench realdata``: the perception code on the shared real footage.

Rows (same format as every group; the baseline runs in the same process on the same images):

* visual pixel F1 on each real fire photo of ``fire_rgb_masks``, leave-one-out: the shipped
  recipe (``comets train --sensor visual --images`` with the other photo plus simulated frames)
  against Chen et al.'s colour rule, and the pooled figure over both photos;
* homography corner error on the graffiti pair (ground truth ``H1to2p``) and on two stronger
  viewpoints of it (graf2 warped further by a known perspective), ours (``aiip.registration``:
  cluster path, SIFT fallback, LMedS + Fair) against ``cv2.findHomography`` on SIFT with Lowe's
  ratio test and ``USAC_MAGSAC``;
* infrared on the real thermal video of ``thermal_video`` (no fire in it, so every detection is
  false): frames with a detection, the shipped AGC thermal model (``ir-agc``, levels relative to
  each frame) against Otsu's threshold and the hottest 0.5 % of the pixels (same correction),
  with the burned-in logo left out of all three.

The data is not part of the project (users do not have it): without ``../shared/data`` next to
the repository (or ``COMETS_SHARED_DATA`` pointing to it) the rows are skipped with a message on
stderr.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import cv2
import numpy as np

from benchmarks.harness import Row

#: The shared real data: ``COMETS_SHARED_DATA``, else ``../shared/data`` next to the repository.
DATA = Path(
    os.environ.get("COMETS_SHARED_DATA")
    or Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
)
CHEN = "Chen et al. 2004 colour rule (same correction)"
MAGSAC = "cv2 SIFT + ratio 0.75 + USAC_MAGSAC"


def _rgb(path: Path) -> np.ndarray:
    return cv2.cvtColor(cv2.imread(str(path), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


def _f1(pred: np.ndarray, truth: np.ndarray) -> tuple[int, int, int]:
    return int((pred & truth).sum()), int(pred.sum()), int(truth.sum())


def _score(tp: int, n_pred: int, n_true: int) -> float:
    p, r = tp / max(n_pred, 1), tp / max(n_true, 1)
    return 2 * p * r / (p + r) if p + r else 0.0


def segmentation_rows(quick: bool) -> list[Row]:
    from aiip.baselines import baseline_detectors
    from aiip.detector import FireDetector
    from deploy.commands.train import train_model, training_pairs
    from deploy.labelled_folder import load_labelled
    from uav_sim.appearance import JPEG_QUALITY_FLOOR
    from uav_sim.imagesets import make_set

    items = load_labelled(DATA / "fire_rgb_masks", "visual")
    qs = list(range(JPEG_QUALITY_FLOOR, 96, 5))
    sims = make_set(200 if quick else 1200, "visual", seed=1, jpeg_quality=qs)
    rows, pooled = [], {"model": [0, 0, 0], "chen": [0, 0, 0]}
    for test in items:
        train = [it for it in items if it.name != test.name]
        r_images, r_masks = training_pairs(train, qs, "visual")
        model = train_model(
            "visual",
            r_images + sims[0],
            r_masks + sims[1],
            seed=0,
            meta={},
            groups=["real"] * len(r_images) + ["sim"] * len(sims[0]),
        )
        chen = baseline_detectors("visual", model.correction, model.min_area)
        counts = {
            "model": _f1(FireDetector(model).mask(test.image), test.mask),
            "chen": _f1(next(iter(chen.values()))(test.image), test.mask),
        }
        for k, c in counts.items():
            pooled[k] = [a + b for a, b in zip(pooled[k], c, strict=True)]
        rows.append(
            Row.compare(
                f"visual pixel F1 {test.name} (trained on the other photo + sim)",
                _score(*counts["model"]),
                "F1",
                CHEN,
                _score(*counts["chen"]),
            )
        )
    rows.append(
        Row.compare(
            "visual pixel F1 both photos pooled (leave-one-out)",
            _score(*pooled["model"]),
            "F1",
            CHEN,
            _score(*pooled["chen"]),
        )
    )
    return rows


def _sift_magsac(a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    sift = cv2.SIFT_create()
    ka, da = sift.detectAndCompute(cv2.cvtColor(a, cv2.COLOR_RGB2GRAY), None)
    kb, db = sift.detectAndCompute(cv2.cvtColor(b, cv2.COLOR_RGB2GRAY), None)
    pairs = cv2.BFMatcher(cv2.NORM_L2).knnMatch(da, db, k=2)
    good = [m for m, n in (p for p in pairs if len(p) == 2) if m.distance < 0.75 * n.distance]
    pa = np.float64([ka[m.queryIdx].pt for m in good])
    pb = np.float64([kb[m.trainIdx].pt for m in good])
    cv2.setRNGSeed(0)
    H, _ = cv2.findHomography(pa, pb, cv2.USAC_MAGSAC, 3.0)
    return H


def stronger_view(width: int, height: int, level: int) -> np.ndarray:
    """A known perspective warp that tilts graf2's view further (``level`` 0 = none)."""
    c = np.float32([[0, 0], [width - 1, 0], [width - 1, height - 1], [0, height - 1]])
    d = c.copy()
    k = 0.07 * level
    d[0] += [k * width, 0.5 * k * height]
    d[1] += [-0.3 * k * width, 0.2 * k * height]
    d[3] += [0.6 * k * width, -0.1 * k * height]
    return cv2.getPerspectiveTransform(c, d).astype(np.float64)


def homography_rows(quick: bool) -> list[Row]:
    from aiip.homography import corner_error
    from aiip.registration import register_pair

    g1, g2 = _rgb(DATA / "graf" / "graf1.png"), _rgb(DATA / "graf" / "graf2.png")
    H12 = np.loadtxt(DATA / "graf" / "H1to2p")
    h, w = g1.shape[:2]
    rows = []
    for level in (0, 2) if quick else (0, 2, 4):
        E = stronger_view(w, h, level)
        b = g2 if level == 0 else cv2.warpPerspective(g2, E, (w, h))
        truth = E @ H12
        reg = register_pair(g1, b)
        ours = corner_error(reg.H, truth, w, h) if reg.ok else float("inf")
        H_cv = _sift_magsac(g1, b)
        peer = corner_error(H_cv, truth, w, h) if H_cv is not None else float("inf")
        name = "graffiti 1->2" if level == 0 else f"graffiti 1->2, view tilted further ({level})"
        rows.append(Row.compare(f"homography corner px, {name}", ours, "px", MAGSAC, peer))
    return rows


#: The burned-in "ICI" logo of the thermal video, at 320x256: left out of every detector.
THERMAL_LOGO = (slice(0, 35), slice(0, 60))


def thermal_frames(limit: int | None = None) -> list[np.ndarray]:
    """The real thermal video's frames, grey, downscaled to 320x256 (the mission's size)."""
    cap = cv2.VideoCapture(str(DATA / "thermal_video" / "example2.mp4"))
    frames: list[np.ndarray] = []
    while limit is None or len(frames) < limit:
        ok, frame = cap.read()
        if not ok:
            break
        grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        frames.append(cv2.resize(grey, (320, 256), interpolation=cv2.INTER_AREA))
    cap.release()
    return frames


def thermal_rows(quick: bool) -> list[Row]:
    from aiip.baselines import baseline_detectors
    from aiip.detector import FireDetector

    frames = thermal_frames(60 if quick else None)
    if not frames:
        return []
    ignore = np.zeros(frames[0].shape, bool)
    ignore[THERMAL_LOGO] = True
    det = FireDetector.load("ir-agc", ignore=ignore)
    ours = sum(bool(det.mask(f).any()) for f in frames)
    # the baselines take no mask: the logo is painted over with the frame's median instead
    painted = [np.where(ignore, np.uint8(np.median(f[~ignore])), f) for f in frames]
    rows = []
    for name, rule in baseline_detectors("ir", det.model.correction, det.model.min_area).items():
        theirs = sum(bool(rule(f).any()) for f in painted)
        rows.append(
            Row.compare(
                f"IR frames with a (false) detection, real thermal video, {len(frames)} frames",
                ours,
                "frames",
                f"{name} (same correction)",
                theirs,
            )
        )
    return rows


def run(quick: bool) -> list[Row]:
    if not DATA.is_dir():
        print(
            f"bench realdata: {DATA.resolve()} not found (the shared real footage); rows skipped",
            file=sys.stderr,
        )
        return []
    return homography_rows(quick) + segmentation_rows(quick) + thermal_rows(quick)
