"""``comets stabilize INPUT --out FILE``: stabilize a video or an image folder (paper §3.3).

Prints the mean interframe PSNR before and after (after: over the pixels covered in both
consecutive stabilized frames).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from deploy.errors import UsageError

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mkv", ".mov")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("stabilize", help="stabilize a video or an image folder")
    p.add_argument("input", metavar="INPUT", help="a video file or a folder of images")
    p.add_argument("--out", required=True, help="video file (.mp4/.avi) or folder for PNGs")
    p.add_argument("--max-frames", type=int, default=None)
    p.add_argument(
        "--anchor",
        default="hybrid",
        choices=("hybrid", "keyframe", "previous"),
        help="hybrid: frame-to-frame chain corrected by keyframes (default); keyframe: "
        "register each frame to its keyframe; previous: plain frame-to-frame chain",
    )
    p.set_defaults(func=run)


def read_frames(path: Path, max_frames: int | None = None) -> tuple[list, float]:
    """RGB (or grey) ``uint8`` frames of a video file or an image folder, and the frame rate."""
    import cv2

    frames = []
    fps = 25.0
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        for f in files[:max_frames]:
            img = cv2.imread(str(f), cv2.IMREAD_COLOR)
            if img is None:
                raise ValueError(f"cannot read {f}")
            frames.append(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))
    else:
        cap = cv2.VideoCapture(str(path))
        if not cap.isOpened():
            raise ValueError(f"cannot open video {path}")
        fps = cap.get(cv2.CAP_PROP_FPS) or fps
        while max_frames is None or len(frames) < max_frames:
            ok, img = cap.read()
            if not ok:
                break
            frames.append(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))
        cap.release()
    if len(frames) < 2:
        raise ValueError(f"{path}: fewer than two frames")
    return frames, fps


def write_frames(path: Path, frames: list, fps: float) -> None:
    import cv2

    if path.suffix.lower() in VIDEO_SUFFIXES:
        h, w = frames[0].shape[:2]
        fourcc = cv2.VideoWriter_fourcc(*("mp4v" if path.suffix.lower() == ".mp4" else "MJPG"))
        writer = cv2.VideoWriter(str(path), fourcc, fps, (w, h))
        if not writer.isOpened():
            raise ValueError(f"cannot write video {path}")
        for f in frames:
            writer.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
        writer.release()
        return
    path.mkdir(parents=True, exist_ok=True)
    for i, f in enumerate(frames):
        cv2.imwrite(str(path / f"frame_{i:05d}.png"), cv2.cvtColor(f, cv2.COLOR_RGB2BGR))


def run(args: argparse.Namespace) -> int:
    from aiip.stabilize import StabilizeParams, Stabilizer, interframe_psnr, warp_to_reference

    try:
        frames, fps = read_frames(Path(args.input), args.max_frames)
    except ValueError as exc:
        raise UsageError(str(exc)) from exc
    stab = Stabilizer(StabilizeParams(anchor=args.anchor))
    out, Hs, failed = [], [], 0
    start = time.perf_counter()
    for i, f in enumerate(frames):  # loop over frames
        try:
            info = stab.update(f)
        except ValueError as exc:  # e.g. a frame of another size in the folder
            raise UsageError(f"frame {i}: {exc}") from exc
        failed += not info.ok
        Hs.append(info.H)
        out.append(warp_to_reference(f, info.H))
    per_frame = (time.perf_counter() - start) / len(frames)
    try:
        write_frames(Path(args.out), out, fps)
    except ValueError as exc:
        raise UsageError(str(exc)) from exc
    before, after = interframe_psnr(frames), interframe_psnr(out, Hs)
    h, w = frames[0].shape[:2]
    print(f"frames: {len(frames)} ({w}x{h}), {per_frame * 1e3:.2f} ms per frame (incl. warp)")
    print(f"mean interframe PSNR before: {before:.2f} dB")
    print(f"mean interframe PSNR after:  {after:.2f} dB")
    print(
        f"keyframe re-anchors: {stab.reanchors}, frames rejected by the checks (kept at the last "
        f"transform): {failed} of {len(frames) - 1}"
    )
    print(f"wrote {args.out}")
    return 0
