"""``comets characterize``: P_D / P_F of fire segmentation, the paper's Table I (§3.1.3).

``comets characterize [--sensor visual|ir] [--images DIR] [--model FILE] [--jpeg-quality Q…]
[--json]`` prints the Table I layout for a held-out simulated mission set (default: frames with
distractors, at the channel's JPEG quality floor) or for a folder of labelled images (as given:
pixel masks in ``masks/`` or YOLO boxes in ``labels/``), the pixel precision/recall/F1 (masks),
the baselines on the same images (visual: Chen et al.'s colour rule; IR: Otsu and the hottest
0.5 % of the pixels), and the curve of P_D / P_F against JPEG quality (paper §6: which compression
keeps perception correct). ``--store`` writes that curve into the model file, where the AIIP node
reads its (P_D, P_F) per frame quality. With ``--json`` stdout holds one JSON document and the
tables go to stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from deploy.errors import UsageError

DEFAULT_QUALITIES = (10, 20, 30, 40, 50, 60, 70, 80, 90, 95)
SIM_IMAGES = 600
SIM_SEED = 20061  # distinct from every training seed used for the shipped models


def _classes(text: str) -> list[int]:
    try:
        out = [int(c) for c in text.split(",") if c.strip()]
    except ValueError:
        msg = f"expected comma-separated class ids, got {text!r}"
        raise argparse.ArgumentTypeError(msg) from None
    if any(c < 0 for c in out):
        raise argparse.ArgumentTypeError(f"class ids must be >= 0, got {text!r}")
    return out


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "characterize",
        help="P_D / P_F of fire segmentation (Table I)",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument(
        "--sensor",
        choices=("visual", "ir"),
        action="append",
        help="sensor(s) to characterize (default: both; a folder needs one)",
    )
    p.add_argument(
        "--images", type=Path, metavar="DIR", help="folder images/ + masks/ or labels/ (YOLO)"
    )
    p.add_argument(
        "--model",
        metavar="FILE",
        help="model file, or a shipped model by name: visual, ir, ir-agc (default: the "
        "sensor's shipped model)",
    )
    p.add_argument(
        "--jpeg-quality",
        type=int,
        nargs="+",
        metavar="Q",
        help="qualities of the P_D / P_F curve (default 10 20 ... 90 95)",
    )
    p.add_argument(
        "--sim", type=int, default=SIM_IMAGES, metavar="N", help="simulated frames without --images"
    )
    p.add_argument("--seed", type=int, default=SIM_SEED, help="seed of the simulated set")
    p.add_argument(
        "--looks",
        type=int,
        default=0,
        metavar="N",
        help="P_D against pixels on target from N simulated looks at small fires "
        "(uav_sim.looks; 0: from the characterization set)",
    )
    p.add_argument(
        "--agc",
        action="store_true",
        help="simulated IR frames of a thermal camera with automatic gain (uav_sim.thermal): "
        "gain and offset over the whole 8-bit range",
    )
    p.add_argument(
        "--fire-classes", type=_classes, default=[0], metavar="IDS", help="YOLO fire class ids"
    )
    p.add_argument(
        "--distractor-classes",
        type=_classes,
        default=None,
        metavar="IDS",
        help="YOLO distractor class ids (default: every non-fire class)",
    )
    p.add_argument("--json", action="store_true", help="print the results as JSON on stdout")
    p.add_argument(
        "--store",
        action="store_true",
        help="store the measured curve in the model file (with --model)",
    )
    p.set_defaults(func=run)


def _one_sensor(args: argparse.Namespace, sensor: str, qualities: list[int]) -> tuple:
    from aiip.baselines import baseline_detectors
    from aiip.characterize import characterize, characterize_boxes, jpeg_curve
    from aiip.detector import FireDetector, load_model
    from deploy.commands.train import load_pairs
    from uav_sim.appearance import JPEG_QUALITY_FLOOR, jpeg_roundtrip
    from uav_sim.imagesets import make_set

    model = load_model(args.model if args.model else sensor)
    if model.sensor != sensor:
        raise ValueError(f"--model holds a {model.sensor} model, not {sensor}")
    det = FireDetector(model)
    boxes = False
    if args.images:
        items = load_pairs(args.images, sensor)
        originals = [it.image for it in items]
        boxes = all(it.mask is None for it in items)
        truths = [it.boxes if boxes else it.truth(args.fire_classes) for it in items]
        table_images = originals  # as given
        kind = "YOLO boxes" if boxes else "masks"
        where = f"{args.images} ({len(originals)} images with {kind}, as given)"
    else:
        if args.sim < 1:
            raise ValueError(f"--sim: expected >= 1, got {args.sim}")
        agc = args.agc and sensor == "ir"
        originals, truths = make_set(args.sim, sensor, seed=args.seed, jpeg_quality=None, agc=agc)
        table_images = [jpeg_roundtrip(i, JPEG_QUALITY_FLOOR) for i in originals]
        where = (
            f"simulated mission set, {args.sim} frames, seed {args.seed}, "
            f"JPEG quality {JPEG_QUALITY_FLOOR} (channel floor)" + (", AGC-varied" if agc else "")
        )
    box_kw = {"fire_classes": args.fire_classes, "distractor_classes": args.distractor_classes}

    def measure(detect, images):
        if boxes:
            return characterize_boxes(images, truths, detect, sensor=sensor, **box_kw)
        return characterize(images, truths, detect, sensor=sensor)

    c = measure(det.mask, table_images)
    base = {
        name: measure(fn, table_images).to_dict()
        for name, fn in baseline_detectors(sensor, model.correction, model.min_area).items()
    }
    eight_bit = all(i.dtype.name == "uint8" for i in originals)
    curve = (
        jpeg_curve(
            originals,
            truths,
            det.mask,
            qualities,
            sensor=sensor,
            compress=jpeg_roundtrip,
            boxes=boxes,
            **(box_kw if boxes else {}),
        )
        if eight_bit
        else []
    )
    if args.store:
        if not eight_bit or boxes:
            raise ValueError("--store needs 8-bit images with masks (the JPEG curve)")
        from dataclasses import replace

        from deploy.commands.train import characterization_table

        table = characterization_table(model, originals, truths)
        replace(model, characterization=table).save(args.model)
    pixels = None
    if args.looks > 0:  # P_D against pixels on target, for DACLE's eq. 12
        from aiip.pixels_on_target import pd_by_pixels
        from uav_sim.looks import small_fire_looks

        cam = "ir" if sensor == "ir" else "visual"
        images, masks, _ = small_fire_looks(args.looks, cam=cam, seed=args.seed)
        pixels = pd_by_pixels(images, masks, det.mask).to_dict()
        pixels["set"] = (
            f"{args.looks} simulated looks at small fires (heliv/{cam}), seed {args.seed}"
        )
    elif not boxes:
        from aiip.pixels_on_target import pd_by_pixels

        pixels = pd_by_pixels(table_images, truths, det.mask).to_dict()
    out = {**c.to_dict(), "set": where, "jpeg_curve": curve, "baselines": base}
    return c, {**out, "pd_vs_pixels": pixels}


def _fmt(v: float) -> str:
    return "  -  " if v != v else f"{v:.3f}"


def _no_nan(obj: object) -> object:
    """``obj`` with NaN floats as None (JSON has no NaN)."""
    if isinstance(obj, float):
        return None if obj != obj else obj
    if isinstance(obj, dict):
        return {k: _no_nan(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_no_nan(v) for v in obj]
    return obj


def run(args: argparse.Namespace) -> int:
    from aiip.characterize import format_table_i
    from aiip.detector import DEFAULT_MODELS

    sensors = args.sensor or ["visual", "ir"]
    qualities = args.jpeg_quality or list(DEFAULT_QUALITIES)
    if len(sensors) > 1 and (args.images or args.model):
        raise UsageError("--images and --model need exactly one --sensor")
    if any(not 1 <= q <= 100 for q in qualities):
        raise UsageError(f"--jpeg-quality: expected 1..100, got {qualities}")
    if args.store and (not args.model or args.model in DEFAULT_MODELS):
        raise UsageError("--store needs --model FILE (the shipped models are rebuilt by train)")
    results, out = [], []
    try:
        for sensor in sensors:
            c, o = _one_sensor(args, sensor, qualities)
            results.append(c)
            out.append(o)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    text = sys.stderr if args.json else sys.stdout
    print(format_table_i(results), file=text)
    for o in out:
        print(f"\n{o['sensor']}: {o['set']}", file=text)
        print(
            "  detector                         P_D     P_F  false blobs  fire seen  pixel P  R"
            "      F1",
            file=text,
        )
        rows = [("model", o), *o["baselines"].items()]
        for name, r in rows:
            seen = f"{r['fire_images_detected']}/{r['fire_images']}"
            print(
                f"  {name:<30} {100 * r['pd']:5.1f}% {100 * r['pf']:5.1f}%  {r['false_blobs']:>9d}"
                f"  {seen:>9}  {_fmt(r['pixel_precision'])}  {_fmt(r['pixel_recall'])}  "
                f"{_fmt(r['pixel_f1'])}",
                file=text,
            )
        if o["jpeg_curve"]:
            c = o["jpeg_curve"]
            print("  JPEG quality  " + " ".join(f"{x['quality']:>6d}" for x in c), file=text)
            print("  P_D           " + " ".join(f"{100 * x['pd']:5.1f}%" for x in c), file=text)
            print("  P_F           " + " ".join(f"{100 * x['pf']:5.1f}%" for x in c), file=text)
        if o.get("pd_vs_pixels"):
            px = o["pd_vs_pixels"]
            bins = [b for b in px["bins"] if b["objects"]]
            print(
                "  pixels on target " + " ".join(f"{b['pixels_from']:>5d}+" for b in bins),
                file=text,
            )
            print(
                "  P_D              " + " ".join(f"{100 * b['pd']:5.1f}%" for b in bins), file=text
            )
            print(
                f"  fit: P_D(n) = {px['pd_max']:.3f} / (1 + ({px['n50']:.1f} / n)"
                f"^(1/{px['width']:.2f}))",
                file=text,
            )
    if args.json:
        doc = _no_nan(out)
        print(json.dumps(doc[0] if len(doc) == 1 else doc, indent=2))
    return 0
