"""``comets characterize``: P_D / P_F of fire segmentation, the paper's Table I (§3.1.3).

``comets characterize [--sensor visual|ir] [--images DIR] [--model FILE] [--jpeg-quality Q…]
[--json FILE]`` prints the Table I layout for a held-out simulated mission set (default: frames
with distractors, at the channel's JPEG quality floor) or for a folder of image/mask pairs (as
given), the pixel precision/recall/F1, and the curve of P_D / P_F against JPEG quality (paper §6:
which compression keeps perception correct). ``--store`` writes that curve into the model file,
where the AIIP node reads its (P_D, P_F) per frame quality.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

DEFAULT_QUALITIES = (10, 20, 30, 40, 50, 60, 70, 80, 90, 95)
SIM_IMAGES = 600
SIM_SEED = 20061  # distinct from every training seed used for the shipped models


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("characterize", help="P_D / P_F of fire segmentation (Table I)")
    p.add_argument(
        "--sensor",
        choices=("visual", "ir"),
        action="append",
        help="sensor(s) to characterize (default: both; a folder needs one)",
    )
    p.add_argument("--images", type=Path, metavar="DIR", help="folder of image/mask pairs")
    p.add_argument("--model", type=Path, metavar="FILE", help="model file (default: shipped)")
    p.add_argument(
        "--jpeg-quality",
        type=int,
        nargs="+",
        metavar="Q",
        help="qualities of the P_D / P_F curve (default 10 20 ... 90 95)",
    )
    p.add_argument(
        "--sim",
        type=int,
        default=SIM_IMAGES,
        metavar="N",
        help=f"simulated frames without --images (default {SIM_IMAGES})",
    )
    p.add_argument("--seed", type=int, default=SIM_SEED, help="seed of the simulated set")
    p.add_argument("--json", type=Path, metavar="FILE", help="write the results as JSON")
    p.add_argument(
        "--store",
        action="store_true",
        help="store the measured curve in the model file (with --model)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from aiip.characterize import characterize, format_table_i, jpeg_curve
    from aiip.detector import FireDetector, load_model
    from deploy.commands.train import characterization_table, load_pairs
    from uav_sim.appearance import JPEG_QUALITY_FLOOR, jpeg_roundtrip
    from uav_sim.imagesets import make_set

    sensors = args.sensor or ["visual", "ir"]
    qualities = args.jpeg_quality or list(DEFAULT_QUALITIES)
    try:
        if len(sensors) > 1 and (args.images or args.model):
            raise ValueError("--images and --model need exactly one --sensor")
        if any(not 1 <= q <= 100 for q in qualities):
            raise ValueError(f"--jpeg-quality: expected 1..100, got {qualities}")
        if args.store and not args.model:
            raise ValueError("--store needs --model FILE (the shipped models are rebuilt by train)")
        results, out = [], []
        for sensor in sensors:
            model = load_model(args.model if args.model else sensor)
            if model.sensor != sensor:
                raise ValueError(f"--model holds a {model.sensor} model, not {sensor}")
            det = FireDetector(model)
            if args.images:
                originals, masks, _ = load_pairs(args.images, sensor)
                table_images = originals  # as given
                where = f"{args.images} ({len(originals)} pairs, as given)"
            else:
                if args.sim < 1:
                    raise ValueError(f"--sim: expected >= 1, got {args.sim}")
                originals, masks = make_set(args.sim, sensor, seed=args.seed, jpeg_quality=None)
                table_images = [jpeg_roundtrip(i, JPEG_QUALITY_FLOOR) for i in originals]
                where = (
                    f"simulated mission set, {args.sim} frames, seed {args.seed}, "
                    f"JPEG quality {JPEG_QUALITY_FLOOR} (channel floor)"
                )
            c = characterize(table_images, masks, det.mask, sensor=sensor)
            curve = jpeg_curve(
                originals, masks, det.mask, qualities, sensor=sensor, compress=jpeg_roundtrip
            )
            results.append(c)
            out.append({**c.to_dict(), "set": where, "jpeg_curve": curve})
            if args.store:
                table = characterization_table(model, originals, masks)
                replace(model, characterization=table).save(args.model)
    except ValueError as exc:
        print(f"comets characterize: {exc}", file=sys.stderr)
        return 2
    print(format_table_i(results))
    for o in out:
        print(f"\n{o['sensor']}: {o['set']}")
        print("  JPEG quality  " + " ".join(f"{c['quality']:>6d}" for c in o["jpeg_curve"]))
        print("  P_D           " + " ".join(f"{100 * c['pd']:5.1f}%" for c in o["jpeg_curve"]))
        print("  P_F           " + " ".join(f"{100 * c['pf']:5.1f}%" for c in o["jpeg_curve"]))
    if args.json:
        keys = (
            "sensor",
            "images",
            "pd",
            "pf",
            "pixel_precision",
            "pixel_recall",
            "pixel_f1",
            "jpeg_curve",
            "set",
            "fire_objects",
            "detected_objects",
            "false_images",
        )
        doc = [{k: o[k] for k in keys} for o in out]
        args.json.write_text(json.dumps(doc[0] if len(doc) == 1 else doc, indent=2) + "\n")
    return 0
