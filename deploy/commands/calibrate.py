"""``comets calibrate IMAGES… --pattern 9x6 --square 0.025 --out camera.toml`` (Zhang 2000).

The camera file (:mod:`comets_core.camera_file`) is the one ``comets aiip --camera`` and
``comets sim --camera`` read.
"""

from __future__ import annotations

import argparse

from deploy.errors import RunFailure, UsageError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "calibrate", help="calibrate a camera from chessboard images (writes a camera file)"
    )
    p.add_argument("images", nargs="+", metavar="IMAGE", help="chessboard images")
    p.add_argument("--pattern", default="9x6", help="inner corners COLSxROWS (default 9x6)")
    p.add_argument("--square", type=float, default=0.025, help="square size in metres")
    p.add_argument(
        "--kind", default="visual", choices=("visual", "ir", "photo"), help="camera kind"
    )
    p.add_argument(
        "--out", required=True, help="camera file to write (TOML, read by aiip/sim --camera)"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import cv2

    from aiip.calibration import calibrate_chessboard
    from comets_core.camera_file import save_camera

    try:
        cols, rows = (int(v) for v in args.pattern.lower().split("x"))
    except ValueError:
        raise UsageError(f"--pattern {args.pattern!r}: expected COLSxROWS") from None
    images = []
    for path in args.images:
        img = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise UsageError(f"cannot read {path}")
        images.append(img)
    try:
        cal = calibrate_chessboard(images, (cols, rows), args.square, args.kind)
    except ValueError as exc:
        raise RunFailure(str(exc)) from exc
    save_camera(args.out, cal.camera)
    K, d = cal.camera.K, cal.camera.dist
    print(f"boards used: {len(cal.used)} of {len(images)}")
    print(f"RMS reprojection error: {cal.rms_px:.3f} px")
    print(f"fx={K[0, 0]:.2f} fy={K[1, 1]:.2f} cx={K[0, 2]:.2f} cy={K[1, 2]:.2f}")
    print("dist (k1 k2 p1 p2 k3): " + " ".join(f"{v:.5f}" for v in d))
    print(f"wrote {args.out}")
    return 0
