"""``comets train --sensor visual|ir [--images DIR] --out MODEL``: train a fire segmentation model.

With ``--images DIR`` it trains on a folder of labelled images (``DIR/images/NAME.*`` with
``DIR/masks/NAME.png`` or YOLO ``DIR/labels/NAME.txt``, paired by name; with ``--sim N`` plus N
simulated frames); without, on a seeded simulated mission set (``uav_sim.imagesets``). Frames
are trained as the channel delivers them: JPEG at qualities from the channel's floor up (paper
§6). The model's P_D / P_F against JPEG quality (§3.1.3) is then measured on a held-out set
(simulated, a fresh seed, whenever simulated frames were trained on; a folder alone: the
training pairs themselves, an optimistic figure flagged in the model's metadata) and stored.

The shipped defaults are made by (see docs/segmentation.md, aiip/models/PROVENANCE.md)::

    comets train --sensor visual --images ../shared/data/fire_rgb_masks --sim 1200 \
        --out aiip/models/visual_lut.npz
    comets train --sensor ir --out aiip/models/ir_anfis.npz
    comets train --sensor ir --response agc --out aiip/models/ir_agc.npz

``--response`` (IR) says how the camera's 8-bit grey levels relate to the scene: "intensity"
for a fixed-gain camera (the paper's non-thermal micro-camera, the simulated mission's; the
default) or "agc" for a thermal camera with automatic gain (levels relative to each frame,
``aiip.ir_relative``; simulated frames then come from the AGC camera of ``uav_sim.thermal``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from deploy.errors import UsageError

if TYPE_CHECKING:  # the image libraries load only when a command runs
    from aiip.labelled import LabelledImage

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
        default=None,
        metavar="N",
        help=f"simulated training frames (default {SIM_TRAIN_IMAGES} without --images, 0 with it)",
    )
    p.add_argument("--seed", type=int, default=1, help="seed of the simulated set and splits")
    p.add_argument(
        "--real-share",
        type=float,
        default=REAL_SHARE,
        metavar="F",
        help="visual with --images and --sim: the photos' share of the colour histograms "
        f"(default {REAL_SHARE})",
    )
    p.add_argument(
        "--jpeg-quality",
        type=int,
        nargs="+",
        metavar="Q",
        help="channel qualities to train on (default: floor..95 in steps of 5)",
    )
    p.add_argument(
        "--response",
        choices=("intensity", "agc"),
        default="intensity",
        help="IR: fixed-gain intensity camera (default) or thermal camera with automatic gain",
    )
    p.add_argument(
        "--no-characterize",
        action="store_true",
        help="skip measuring the P_D / P_F table stored with the model",
    )
    p.set_defaults(func=run)


def load_pairs(folder: Path, sensor: str) -> list[LabelledImage]:
    """The labelled images of ``folder`` (see :mod:`deploy.labelled_folder`), as ``UsageError``
    with one line naming the file when something is missing or malformed."""
    from deploy.labelled_folder import load_labelled

    try:
        return load_labelled(folder, sensor)
    except (OSError, ValueError) as exc:
        raise UsageError(str(exc)) from None


def training_pairs(
    items: list[LabelledImage], qualities: list[int], sensor: str
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Images and masks to train on: each item as given and recompressed at each quality.

    Copies are made per item (:func:`aiip.labelled.with_jpeg_copies`), so every copy keeps its
    own source's mask whatever the image sizes; the lists are then read off the same objects.
    """
    from aiip.labelled import check_pairs, with_jpeg_copies
    from uav_sim.appearance import jpeg_roundtrip

    pairs = with_jpeg_copies(items, qualities, jpeg_roundtrip)
    images = [p.image for p in pairs]
    masks = [training_truth(p, sensor) for p in pairs]
    check_pairs(images, masks, [f"{p.name} ({p.variant})" for p in pairs])
    return images, masks


def training_truth(item: LabelledImage, sensor: str) -> np.ndarray:
    """Pixel ground truth of one item: its mask, or the fire pixels inside its fire boxes."""
    if item.mask is not None:
        return item.mask
    from aiip.box_truth import fire_pixels_in_boxes

    return fire_pixels_in_boxes(item.image, item.boxes, sensor)


def _qualities(args: argparse.Namespace) -> list[int]:
    from uav_sim.appearance import JPEG_QUALITY_FLOOR

    qs = args.jpeg_quality or list(range(JPEG_QUALITY_FLOOR, 96, 5))
    bad = [q for q in qs if not 1 <= q <= 100]
    if bad:
        raise ValueError(f"--jpeg-quality: expected 1..100, got {bad}")
    return qs


#: The visual recipe for real photos (with or without simulated frames), docs/segmentation.md:
#: few photos must give a table that generalizes, not one that memorizes them.
REAL_RECIPE = {
    "sigma": 16.0,  # wide kernel in RGB levels: neighbouring colours of seen ones count too
    "weights": (3.0,),  # Bayes decision: fire where p(c | fire) > 3 p(c | background)
    "threshold": 0.0,
    "core_weights": (1.0, 10.0, 100.0, 1000.0, 10000.0),  # confirmation: chosen on validation
    "core_sigma": 8.0,
    "prior_weight": 0.3,  # Chen et al.'s colour rule as 30 % of the fire-colour histogram
    "core_shares": (0.0, 0.02, 0.05, 0.1, 0.15, 0.2, 0.3),  # core share of a region, chosen
}
REAL_SHARE = 0.4  # real photos' share of the histograms when mixed with simulated frames
#: With simulated frames too, the confirmation (flame-core) table and its level come from them
#: alone: a few hand-drawn masks leave flame-lit glow and steam outside the fire, which as
#: "false alarms" made the level stricter and cost simulated fires (P_D 95.9 -> 91.8 %,
#: docs/segmentation.md). Segmentation still mixes in the photos.
SIM_CORE = {"core_group_shares": {"real": 0.0, "sim": 1.0}, "core_val_groups": ("sim",)}


def train_model(
    sensor: str,
    images: list,
    masks: list,
    *,
    seed: int,
    meta: dict,
    groups: list[str] | None = None,
    real_share: float = REAL_SHARE,
    response: str = "intensity",
):
    """Train the model of ``sensor`` on pairs (already compressed as wanted). Visual models
    with real photos among them (``groups`` has "real") use :data:`REAL_RECIPE`."""
    if sensor == "visual":
        from aiip.visual_lut import GRID, train_visual_lut

        if groups is None or "real" not in groups:
            return train_visual_lut(images, masks, seed=seed, meta=meta)
        from aiip.colour_rule import chen_cells

        core = SIM_CORE if "sim" in groups else {}
        recipe = {**REAL_RECIPE, **core, "real_share": real_share, "prior": "chen2004"}
        meta = {**meta, "recipe": recipe}
        return train_visual_lut(
            images,
            masks,
            seed=seed,
            meta=meta,
            groups=groups,
            group_shares={"real": real_share, "sim": 1.0 - real_share},
            prior=chen_cells(GRID),
            **REAL_RECIPE,
            **core,
        )
    from aiip.ir_threshold import train_ir_threshold

    return train_ir_threshold(images, masks, seed=seed, meta=meta, response=response)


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


def _provenance(items: list[LabelledImage], folder: Path) -> list[dict]:
    """Where every training image came from: file, size, SHA-256 (recorded in the model)."""
    import hashlib

    out = []
    for it in items:
        path = Path(it.meta.get("path", ""))
        digest = hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else None
        h, w = it.shape
        out.append(
            {
                "name": it.name,
                "file": str(path.relative_to(folder.parent)) if digest else it.name,
                "size": [w, h],
                "sha256": digest,
            }
        )
    return out


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from uav_sim.imagesets import make_set

    try:
        qs = _qualities(args)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    rng = np.random.default_rng(args.seed)
    n_sim = args.sim if args.sim is not None else (0 if args.images else SIM_TRAIN_IMAGES)
    if not args.images and n_sim < 10:
        raise UsageError(f"--sim: need at least 10 frames, got {n_sim}")
    if n_sim < 0:
        raise UsageError(f"--sim: expected >= 0, got {n_sim}")
    if args.response != "intensity" and args.sensor != "ir":
        raise UsageError("--response: only for --sensor ir")
    agc = args.response == "agc"
    t_images: list[np.ndarray] = []
    t_masks: list[np.ndarray] = []
    meta: dict = {"jpeg_qualities": qs}
    if args.sensor == "ir":
        meta["response"] = args.response
    items: list[LabelledImage] = []
    n_real = 0
    if args.images:
        items = load_pairs(args.images, args.sensor)
        # originals plus each channel quality: the table must hold compressed colours too
        t_images, t_masks = training_pairs(items, qs, args.sensor)
        n_real = len(t_images)
        meta["real_images"] = _provenance(items, args.images)
        meta["real_pairs"] = len(t_images)
    if not 0 < args.real_share <= 1:
        raise UsageError(f"--real-share: expected 0 < F <= 1, got {args.real_share}")
    if n_sim:
        s_images, s_masks = make_set(n_sim, args.sensor, seed=args.seed, jpeg_quality=qs, agc=agc)
        t_images += s_images
        t_masks += s_masks
        generator = "uav_sim.imagesets" + (" (AGC camera, uav_sim.thermal)" if agc else "")
        meta["simulated"] = {"frames": n_sim, "seed": args.seed, "generator": generator}
    meta["trained_on"] = "+".join(
        k for k, on in (("folder", bool(items)), ("simulated", bool(n_sim))) if on
    )
    meta["command"] = "comets " + " ".join(sys.argv[1:]) if sys.argv[0].endswith("comets") else ""
    try:
        model = train_model(
            args.sensor,
            t_images,
            t_masks,
            seed=int(rng.integers(2**31)),
            meta=meta,
            groups=["real"] * n_real + ["sim"] * (len(t_images) - n_real),
            real_share=args.real_share,
            response=args.response,
        )
        if not args.no_characterize:
            if items and not n_sim:
                c_images = [it.image for it in items]
                c_masks = [training_truth(it, args.sensor) for it in items]
                model.meta["characterized_on"] = "training pairs (optimistic)"
            else:  # fresh simulated frames: what the simulated mission's frames look like
                c_seed = args.seed + SIM_CHAR_SEED_OFFSET
                c_images, c_masks = make_set(
                    SIM_CHAR_IMAGES, args.sensor, seed=c_seed, jpeg_quality=None, agc=agc
                )
                model.meta["characterized_on"] = (
                    f"simulated, {SIM_CHAR_IMAGES} frames, seed {c_seed}"
                    + (", AGC camera" if agc else "")
                )
            model = replace(
                model, characterization=characterization_table(model, c_images, c_masks)
            )
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    model.save(args.out)
    print(f"wrote {args.out}: {args.sensor} model; {_summary(model)}")
    pr = getattr(model, "pr", None)
    if pr is not None:  # the validation curve the visual threshold was chosen from
        f1 = pr.f_beta(1.0)
        best = int(np.argmin(np.abs(pr.thresholds - model.threshold)))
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
