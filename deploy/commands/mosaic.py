"""``comets mosaic IMAGES… --out FILE``: an overview mosaic (paper §3.3, Figure 9)."""

from __future__ import annotations

import argparse

from deploy.errors import RunFailure, UsageError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("mosaic", help="build a mosaic from overlapping images, in order")
    p.add_argument("images", nargs="+", metavar="IMAGE", help="images, consecutive ones overlap")
    p.add_argument("--out", required=True, help="image file to write")
    p.add_argument("--reference", type=int, default=None, help="reference image (default: middle)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import cv2

    from aiip.mosaic import PairRejected, build_mosaic
    from deploy.commands.match import read_images

    images = read_images(args.images)
    if args.reference is not None and not 0 <= args.reference < len(images):
        raise UsageError(f"--reference: {args.reference} outside 0..{len(images) - 1}")
    try:
        mos = build_mosaic(images, reference=args.reference)
    except PairRejected as exc:
        raise RunFailure(str(exc)) from None
    except ValueError as exc:  # e.g. a canvas that would be absurdly large
        raise RunFailure(str(exc)) from None
    if not cv2.imwrite(args.out, cv2.cvtColor(mos.image, cv2.COLOR_RGB2BGR)):
        raise UsageError(f"cannot write {args.out}")
    h, w = mos.image.shape[:2]
    for i, r in enumerate(mos.registrations):
        a = r.assessment
        print(
            f"pair {i}-{i + 1}: {r.path} path, {a.inliers}/{a.matches} inliers, "
            f"sigma {a.sigma_px:.2f} px"
        )
    print(f"mosaic {w}x{h} px from {len(images)} images, 0 of {len(images) - 1} pairs rejected")
    print(f"coverage {100 * mos.coverage.mean():.1f} % of the canvas; wrote {args.out}")
    return 0
