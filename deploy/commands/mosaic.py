"""``comets mosaic IMAGES… --out FILE``: an overview mosaic (paper §3.3, Figure 9)."""

from __future__ import annotations

import argparse
import sys


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("mosaic", help="build a mosaic from overlapping images, in order")
    p.add_argument("images", nargs="+", metavar="IMAGE", help="images, consecutive ones overlap")
    p.add_argument("--out", required=True, help="image file to write")
    p.add_argument("--reference", type=int, default=None, help="reference image (default: middle)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import cv2

    from aiip.mosaic import build_mosaic
    from deploy.commands.match import read_rgb

    images = []
    for path in args.images:
        img = read_rgb(path)
        if img is None:
            print(f"comets mosaic: cannot read {path}", file=sys.stderr)
            return 2
        images.append(img)
    try:
        mos = build_mosaic(images, reference=args.reference)
    except ValueError as exc:
        print(f"comets mosaic: {exc}", file=sys.stderr)
        return 1
    if not cv2.imwrite(args.out, cv2.cvtColor(mos.image, cv2.COLOR_RGB2BGR)):
        print(f"comets mosaic: cannot write {args.out}", file=sys.stderr)
        return 2
    h, w = mos.image.shape[:2]
    print(f"mosaic {w}x{h} px from {len(images)} images, inliers per pair: {mos.inliers}")
    print(f"coverage {100 * mos.coverage.mean():.1f} % of the canvas; wrote {args.out}")
    return 0
