"""``comets aiip``: one camera's AIIP, on the blackboard or on a recorded flight.

On the blackboard (on board or on the ground: only where the process runs differs)::

    comets aiip --uav heliv --cam ir --scenario lousa --connect tcp/10.77.0.1:7447 --mission m

On a recorded flight (a video or image folder, a pose-log CSV and the camera's TOML, see
``uav_sim.recorded``), without any blackboard: each frame's measures as JSON lines in ``--out``,
and with ``--json`` one JSON document on stdout (counts and every frame's measures)::

    comets aiip --frames flight.mp4 --poses poses.csv --camera ir.toml --scenario lousa \\
        --out measures.jsonl
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from deploy.stop_signals import stop_on_signals


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "aiip", help="run one camera's AIIP on the blackboard or on a recorded flight"
    )
    p.add_argument("--uav", default="heliv", help="vehicle name (keys uav/<uav>/cam/<cam>/…)")
    p.add_argument("--cam", default=None, help="camera name (default: the camera's kind)")
    p.add_argument("--scenario", default="lousa", help="scenario giving the DEM (name or TOML)")
    p.add_argument("--dem", type=Path, default=None, help="DEM file (.npz/.asc) instead")
    p.add_argument("--sensor", choices=("visual", "ir"), default=None, help="detector model")
    p.add_argument(
        "--model",
        default=None,
        metavar="FILE",
        help="trained model file, or a shipped model: visual, ir, ir-agc (a thermal camera with "
        "automatic gain)",
    )
    live = p.add_argument_group("on the blackboard")
    live.add_argument("--connect", action="append", default=[], metavar="ENDPOINT")
    live.add_argument("--listen", action="append", default=[], metavar="ENDPOINT")
    live.add_argument("--mission", default="lousa", help="mission name (key prefix)")
    rec = p.add_argument_group("on a recorded flight")
    rec.add_argument("--frames", type=Path, default=None, metavar="VIDEO|DIR")
    rec.add_argument("--poses", type=Path, default=None, metavar="CSV")
    rec.add_argument("--camera", type=Path, default=None, metavar="TOML")
    rec.add_argument("--quality", type=int, default=75, help="JPEG quality of the channel")
    rec.add_argument("--fps", type=float, default=None, help="frame rate of an image folder")
    rec.add_argument(
        "--out", type=Path, default=None, metavar="FILE", help="write measures as JSON lines"
    )
    rec.add_argument(
        "--json",
        action="store_true",
        help="print one JSON document (counts and measures) on stdout; text goes to stderr",
    )
    p.set_defaults(func=run)


def _dem(args: argparse.Namespace):
    from comets_core.dem import load_dem
    from uav_sim.world import World

    if args.dem is not None:
        return load_dem(args.dem)
    return World(args.scenario, cameras=False).dem


def run(args: argparse.Namespace) -> int:
    from aiip.detector import FireDetector
    from aiip.pipeline import FrameError, FrameProcessor
    from comets_core.camera_file import load_camera
    from deploy.errors import UsageError
    from uav_sim.recorded import RecordedFrames, RecordingError
    from uav_sim.scenario import ScenarioError

    if args.frames is None and (args.json or args.out):
        raise UsageError("--json and --out need --frames (a recorded flight)")
    try:
        dem = _dem(args)
        if args.frames is not None:
            if args.poses is None or args.camera is None:
                raise UsageError("--frames needs --poses and --camera")
            camera = load_camera(args.camera)  # ConfigError is a ValueError: exit 2
            sensor = args.sensor or ("ir" if camera.kind == "ir" else "visual")
            detector = FireDetector.load(args.model or sensor)
            frames = RecordedFrames(
                args.frames,
                args.poses,
                camera,
                uav=args.uav,
                cam=args.cam,
                quality=args.quality,
                fps=args.fps,
            )
            processor = FrameProcessor(detector, dem)
            return _recorded(processor, frames, args.out, args.json, FrameError)
        return _live(args, dem)
    except (RecordingError, ScenarioError, FileNotFoundError, ValueError) as exc:
        raise UsageError(str(exc)) from None


def _recorded(processor, frames, out: Path | None, as_json: bool, frame_error: type) -> int:
    n = found = bad = 0
    sink = open(out, "w") if out is not None else None  # noqa: SIM115 (closed below)
    results = []
    try:
        for k, frame in enumerate(frames):
            n += 1
            try:
                result = processor.process(frame, k)
            except frame_error as exc:
                bad += 1
                print(f"frame {k}: {exc}", file=sys.stderr)
                continue
            found += bool(result.measures.measures)
            if sink is not None or as_json:
                d = result.measures.to_dict()
                d["measures"] = [
                    {key: (v.tolist() if hasattr(v, "tolist") else v) for key, v in m.items()}
                    for m in d["measures"]
                ]
                if sink is not None:
                    sink.write(json.dumps(d) + "\n")
                if as_json:
                    results.append(d)
    finally:
        if sink is not None:
            sink.close()
    line = f"{n} frames, {found} with fire measures, {bad} rejected"
    if as_json:
        print(line, file=sys.stderr)
        doc = {"frames": n, "with_fire": found, "rejected": bad, "results": results}
        print(json.dumps(doc))
    else:
        print(line)
    return 0


def _live(args: argparse.Namespace, dem) -> int:
    from aiip.detector import FireDetector
    from aiip.node import AiipNode
    from aiip.pipeline import FrameProcessor
    from blackboard import Blackboard
    from uav_sim.vehicles import vehicle_model

    cam = args.cam or ("ir" if args.sensor == "ir" else "visual")
    try:
        kind = vehicle_model(args.uav).camera(cam).info.kind
    except (KeyError, ValueError):
        kind = args.sensor or "visual"
    sensor = args.sensor or ("ir" if kind == "ir" else "visual")
    detector = FireDetector.load(args.model or sensor)
    stop = stop_on_signals()
    name = f"aiip-{args.uav}-{cam}"
    with Blackboard.open(
        args.mission,
        name,
        mode="client" if args.connect else "peer",
        connect=args.connect,
        listen=args.listen,
    ) as bb:
        node = AiipNode(bb, args.uav, cam, FrameProcessor(detector, dem)).start()
        print(f"{name}: watching uav/{args.uav}/cam/{cam}/frame (Ctrl-C to stop)")
        try:
            stop.wait()
        finally:
            node.stop()
        print(f"{name}: {node.frames_processed} frames processed, {node.frames_failed} rejected")
    return 0
