"""``comets train --sensor visual|ir [--images DIR] --out MODEL``: train a fire segmentation model.

With ``--images DIR`` it trains on a folder of pairs ``DIR/images/NAME.png|jpg`` +
``DIR/masks/NAME.png`` (non-zero = fire); without, on a seeded simulated mission set
(``uav_sim.imagesets``). Frames are trained as the channel delivers them: JPEG at qualities from
the channel's floor up (paper §6). The model's P_D / P_F against JPEG quality (§3.1.3) is then
measured on a held-out set (simulated: a fresh seed; folder: the training pairs themselves, an
optimistic figure flagged in the model's metadata) and stored with it.

The shipped defaults are made by (see docs/segmentation.md)::

    comets train --sensor visual --out aiip/models/visual_lut.npz
    comets train --sensor ir --out aiip/models/ir_anfis.npz
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

#: Qualities of the stored P_D / P_F curve (paper §6: 10 ... 95).
CURVE_QUALITIES = (10, 20, 30, 40, 50, 60, 70, 80, 90, 95)
SIM_TRAIN_IMAGES = 1200
SIM_CHAR_IMAGES = 600
SIM_CHAR_SEED_OFFSET = 1000


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "train", help="train a fire segmentation model (visual LUT / IR ANFIS)"
    )
    p.add_argument("--sensor", choices=("visual", "ir"), required=True)
    p.add_argument("--images", type=Path, metavar="DIR", help="folder of image/mask pairs")
    p.add_argument("--out", type=Path, required=True, metavar="MODEL", help="output .npz")
    p.add_argument(
        "--sim",
        type=int,
        default=SIM_TRAIN_IMAGES,
        metavar="N",
        help=f"simulated training frames without --images (default {SIM_TRAIN_IMAGES})",
    )
    p.add_argument("--seed", type=int, default=1, help="seed of the simulated set and splits")
    p.add_argument(
        "--jpeg-quality",
        type=int,
        nargs="+",
        metavar="Q",
        help="channel qualities to train on (default: floor..95 in steps of 5)",
    )
    p.add_argument(
        "--no-characterize",
        action="store_true",
        help="skip measuring the P_D / P_F table stored with the model",
    )
    p.set_defaults(func=run)


def load_pairs(folder: Path, sensor: str) -> tuple[list[np.ndarray], list[np.ndarray], list[str]]:
    """Read ``folder/images/NAME.png|jpg`` with ``folder/masks/NAME.png`` (non-zero = fire).

    Visual images come back RGB uint8 HxWx3, infrared ones grey uint8 HxW; masks bool HxW.
    Raises ``ValueError`` naming the file for a missing mask, unreadable file or size mismatch.
    """
    import cv2

    img_dir, mask_dir = folder / "images", folder / "masks"
    if not img_dir.is_dir() or not mask_dir.is_dir():
        raise ValueError(f"{folder}: expected sub-folders images/ and masks/")
    files = sorted(f for f in img_dir.iterdir() if f.suffix.lower() in (".png", ".jpg", ".jpeg"))
    if not files:
        raise ValueError(f"{img_dir}: no .png/.jpg images")
    images, masks, names = [], [], []
    flag = cv2.IMREAD_COLOR if sensor == "visual" else cv2.IMREAD_GRAYSCALE
    for f in files:
        mpath = mask_dir / (f.stem + ".png")
        if not mpath.is_file():
            raise ValueError(f"{f.name}: no mask {mpath}")
        img = cv2.imread(str(f), flag)
        if img is None:
            raise ValueError(f"{f}: not a readable image")
        mask = cv2.imread(str(mpath), cv2.IMREAD_GRAYSCALE)
        if mask is None:
            raise ValueError(f"{mpath}: not a readable mask image")
        if mask.shape != img.shape[:2]:
            raise ValueError(f"{mpath}: mask size {mask.shape} differs from image {img.shape[:2]}")
        images.append(cv2.cvtColor(img, cv2.COLOR_BGR2RGB) if sensor == "visual" else img)
        masks.append(mask > 0)
        names.append(f.stem)
    return images, masks, names


def _qualities(args: argparse.Namespace) -> list[int]:
    from uav_sim.appearance import JPEG_QUALITY_FLOOR

    qs = args.jpeg_quality or list(range(JPEG_QUALITY_FLOOR, 96, 5))
    bad = [q for q in qs if not 1 <= q <= 100]
    if bad:
        raise ValueError(f"--jpeg-quality: expected 1..100, got {bad}")
    return qs


def train_model(sensor: str, images: list, masks: list, *, seed: int, meta: dict):
    """Train the model of ``sensor`` on pairs (already compressed as wanted)."""
    if sensor == "visual":
        from aiip.visual_lut import train_visual_lut

        return train_visual_lut(images, masks, seed=seed, meta=meta)
    from aiip.ir_threshold import train_ir_threshold

    return train_ir_threshold(images, masks, seed=seed, meta=meta)


def characterization_table(model, images: list, masks: list):
    """P_D / P_F of ``model`` at :data:`CURVE_QUALITIES` on uncompressed ``images``."""
    from aiip.characterization_table import CharacterizationTable
    from aiip.characterize import jpeg_curve
    from aiip.detector import FireDetector
    from uav_sim.appearance import jpeg_roundtrip

    curve = jpeg_curve(
        images,
        masks,
        FireDetector(model).mask,
        CURVE_QUALITIES,
        sensor=model.sensor,
        compress=jpeg_roundtrip,
    )
    return CharacterizationTable(
        np.array([c["quality"] for c in curve]),
        np.array([c["pd"] for c in curve]),
        np.array([c["pf"] for c in curve]),
    )


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from uav_sim.appearance import jpeg_roundtrip
    from uav_sim.imagesets import make_set

    try:
        qs = _qualities(args)
        rng = np.random.default_rng(args.seed)
        if args.images:
            images, masks, _ = load_pairs(args.images, args.sensor)
            # originals plus each channel quality: the table must hold compressed colours too
            t_images = list(images) + [jpeg_roundtrip(i, q) for i in images for q in qs]
            t_masks = list(masks) * (1 + len(qs))
            meta = {"trained_on": "folder", "pairs": len(images), "jpeg_qualities": qs}
        else:
            if args.sim < 10:
                raise ValueError(f"--sim: need at least 10 frames, got {args.sim}")
            t_images, t_masks = make_set(args.sim, args.sensor, seed=args.seed, jpeg_quality=qs)
            meta = {"trained_on": "simulated", "frames": args.sim, "jpeg_qualities": qs}
        meta["command"] = (
            "comets " + " ".join(sys.argv[1:]) if sys.argv[0].endswith("comets") else ""
        )
        model = train_model(
            args.sensor, t_images, t_masks, seed=int(rng.integers(2**31)), meta=meta
        )
        if not args.no_characterize:
            if args.images:
                c_images, c_masks = images, masks
                model.meta["characterized_on"] = "training pairs (optimistic)"
            else:
                c_seed = args.seed + SIM_CHAR_SEED_OFFSET
                c_images, c_masks = make_set(
                    SIM_CHAR_IMAGES, args.sensor, seed=c_seed, jpeg_quality=None
                )
                model.meta["characterized_on"] = (
                    f"simulated, {SIM_CHAR_IMAGES} frames, seed {c_seed}"
                )
            model = replace(
                model, characterization=characterization_table(model, c_images, c_masks)
            )
    except ValueError as exc:
        print(f"comets train: {exc}", file=sys.stderr)
        return 2
    model.save(args.out)
    print(f"wrote {args.out}: {args.sensor} model; {_summary(model)}")
    pr = getattr(model, "pr", None)
    if pr is not None:  # the validation curve the visual threshold was chosen from
        f1 = pr.f_beta(1.0)
        best = int(np.argmax(f1))
        picks = sorted({*np.linspace(0, pr.thresholds.size - 1, 8).astype(int).tolist(), best})
        print("validation pixel precision/recall (score threshold, P, R, F1):")
        for i in picks:
            mark = "  <- chosen" if i == best else ""
            p, r = pr.precision[i], pr.recall[i]
            print(f"  {pr.thresholds[i]:10.3g}  {p:.3f}  {r:.3f}  {f1[i]:.3f}{mark}")
    return 0


def _summary(model) -> str:
    meta = model.meta
    parts = [
        f"{k}={meta[k]:.4g}" if isinstance(meta[k], float) else f"{k}={meta[k]}"
        for k in ("val_object_pd", "val_object_pf", "val_precision", "val_recall", "val_rmse")
        if k in meta
    ]
    if model.characterization is not None:
        pd, pf = model.characterization.lookup(40)
        parts.append(f"P_D(q40)={pd:.3f} P_F(q40)={pf:.3f}")
    return " ".join(parts)
