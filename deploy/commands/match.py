"""``comets match IMG_A IMG_B [--json]``: homography from A's pixels to B's (paper §3.3)."""

from __future__ import annotations

import argparse
import json
import sys


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "match", help="match two images and estimate the homography A → B (LMedS + Fair)"
    )
    p.add_argument("image_a", metavar="IMG_A")
    p.add_argument("image_b", metavar="IMG_B")
    p.add_argument("--json", action="store_true", help="print JSON (keys H, matches, inliers)")
    p.add_argument(
        "--method",
        default="lmeds+fair",
        choices=("lmeds+fair", "lmeds", "ransac", "magsac"),
        help="robust estimator (default: the paper's LMedS + Fair)",
    )
    p.add_argument("--max-corners", type=int, default=1000, help="corner windows per image")
    p.set_defaults(func=run)


def read_rgb(path: str):  # noqa: ANN201 - numpy image or None
    """An image file as RGB ``uint8`` (the project convention), or None if unreadable."""
    import cv2

    img = cv2.imread(path, cv2.IMREAD_COLOR)
    return None if img is None else cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def run(args: argparse.Namespace) -> int:
    from aiip.homography import find_homography
    from aiip.matching import MatchParams, match_windows

    images = []
    for path in (args.image_a, args.image_b):
        img = read_rgb(path)
        if img is None:
            print(f"comets match: cannot read {path}", file=sys.stderr)
            return 2
        images.append(img)
    m = match_windows(images[0], images[1], MatchParams(max_corners=args.max_corners))
    res = find_homography(m.src, m.dst, args.method)
    n_in = int(res.inliers.sum())
    if args.json:
        out = {
            "H": None if res.H is None else res.H.tolist(),
            "matches": int(len(m.src)),
            "inliers": n_in,
            "sigma_px": None if res.H is None else float(res.sigma),
            "method": args.method,
        }
        print(json.dumps(out))
    else:
        print(f"matches: {len(m.src)}  inliers: {n_in}  method: {args.method}")
        if res.H is None:
            print("H: not found")
        else:
            print(f"residual sigma: {res.sigma:.3f} px")
            print("H (A pixels -> B pixels):")
            for row in res.H:
                print("  " + "  ".join(f"{v: .6g}" for v in row))
    return 0 if res.H is not None else 1
