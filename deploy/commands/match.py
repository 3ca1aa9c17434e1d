"""``comets match IMG_A IMG_B [--json]``: checked homography from A's pixels to B's (§3.3).

Matches come from the paper's cluster-constrained corner windows, or from SIFT with a ratio
test and a mutual check when the cluster path fails (``--path auto``, :mod:`aiip.registration`).
The estimate is judged by its inlier count, inlier ratio, spread and conditioning; below the
minimums the command prints the reason and exits 1 (JSON ``"ok": false``).
"""

from __future__ import annotations

import argparse
import json
import sys

from deploy.errors import RunFailure, UsageError

#: The minimums of :class:`aiip.registration.Checks` (repeated here so that building the
#: parser does not import the image libraries; a test checks they agree).
MIN_INLIERS = 16
MIN_INLIER_RATIO = 0.25


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "match",
        help="match two images and estimate the homography A → B (LMedS + Fair), checked",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("image_a", metavar="IMG_A")
    p.add_argument("image_b", metavar="IMG_B")
    p.add_argument("--json", action="store_true", help="print one JSON document on stdout")
    p.add_argument(
        "--method",
        default="lmeds+fair",
        choices=("lmeds+fair", "lmeds", "ransac", "magsac"),
        help="robust estimator (the paper's is LMedS + Fair)",
    )
    p.add_argument(
        "--path",
        default="auto",
        choices=("auto", "cluster", "descriptor"),
        help="matches from cluster-constrained corners, SIFT descriptors, or cluster first "
        "with SIFT as fallback",
    )
    p.add_argument("--max-corners", type=int, default=1000, help="corner windows per image")
    p.add_argument("--min-inliers", type=int, default=MIN_INLIERS, help="fewest inliers")
    p.add_argument(
        "--min-inlier-ratio", type=float, default=MIN_INLIER_RATIO, help="inliers / matches"
    )
    p.set_defaults(func=run)


def read_rgb(path: str):  # noqa: ANN201 - numpy image or None
    """An image file as RGB ``uint8`` (the project convention), or None if unreadable."""
    import cv2

    img = cv2.imread(path, cv2.IMREAD_COLOR)
    return None if img is None else cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def read_images(paths: list[str]) -> list:
    """Every path as an RGB image, or ``UsageError`` naming the unreadable one."""
    images = []
    for path in paths:
        img = read_rgb(path)
        if img is None:
            raise UsageError(f"cannot read {path}")
        images.append(img)
    return images


def run(args: argparse.Namespace) -> int:
    from aiip.matching import MatchParams
    from aiip.registration import Checks, register_pair

    if args.min_inliers < 5 or not 0 <= args.min_inlier_ratio <= 1:
        raise UsageError("--min-inliers must be >= 5 and --min-inlier-ratio within 0..1")
    a, b = read_images([args.image_a, args.image_b])
    checks = Checks(min_inliers=args.min_inliers, min_inlier_ratio=args.min_inlier_ratio)
    reg = register_pair(
        a,
        b,
        path=args.path,
        method=args.method,
        params=MatchParams(max_corners=args.max_corners),
        checks=checks,
    )
    s = reg.assessment
    if args.json:
        print(json.dumps({**reg.to_dict(), "method": args.method}))
    else:
        cond = f"{s.condition:.3g}"
        print(
            f"path: {reg.path}  matches: {s.matches}  inliers: {s.inliers} "
            f"({100 * s.inlier_ratio:.0f} %)  spread: {100 * s.spread:.1f} %  "
            f"condition: {cond}  method: {args.method}"
        )
        if reg.ok:
            print(f"residual sigma: {s.sigma_px:.3f} px")
            print("H (A pixels -> B pixels):")
            for row in reg.H:
                print("  " + "  ".join(f"{v: .6g}" for v in row))
    if not reg.ok:
        if args.json:  # the JSON already says why; the one-line reason still goes to stderr
            print(f"comets match: {reg.reason}", file=sys.stderr)
            return 1
        raise RunFailure(reg.reason)
    return 0
