"""``comets sim``: run the simulated fleet (and the control centre) on the blackboard, or offline.

    comets sim --connect tcp/127.0.0.1:7447 --speed 1         # vehicles + control centre nodes
    comets sim --connect tcp/127.0.0.1:7447 --lockstep        # as fast as AIIP keeps up
    comets sim --sweep                                        # §5.2 fire-sensor sweep, offline
    comets sim --list                                         # built-in scenarios
    comets sim --connect ... --replay flight.mp4 --poses poses.csv --camera ir.toml --uav heliv

``--replay`` publishes a recorded flight (video or image folder + pose-log CSV, see
:mod:`uav_sim.recorded`) as the vehicle node would: the same ``uav/<uav>/cam/<cam>/frame`` and
``uav/<uav>/pose`` records, at the recorded pace times ``--speed``, so AIIP processes it exactly
like a simulated one.

Each vehicle publishes through its own node (named after the vehicle), the clock through
``--node`` (default ``sim``) and the tasks through ``control`` (unless ``--no-control``).
"""

from __future__ import annotations

import argparse
import time

from deploy.errors import UsageError
from deploy.stop_signals import stop_on_signals


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("sim", help="run the simulated UAVs and the control centre")
    p.add_argument("--scenario", default="lousa", help="built-in name or TOML file")
    p.add_argument("--mission", default=None, help="mission name (default: the scenario's)")
    p.add_argument("--node", default="sim", help="node name of the simulator clock")
    p.add_argument(
        "--mode", default="client", choices=("peer", "client", "router"), help="Zenoh mode"
    )
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT")
    p.add_argument("--zenoh-config", default=None, metavar="FILE", help="Zenoh json5 file")
    p.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    speed = p.add_mutually_exclusive_group()
    speed.add_argument("--speed", type=float, default=1.0, help="multiple of real time")
    speed.add_argument("--lockstep", action="store_true", help="as fast as the consumers keep up")
    p.add_argument("--duration", type=float, default=None, help="mission seconds, then stop")
    p.add_argument(
        "--cameras",
        default="all",
        help="'all', 'none' or a comma list like heliv/ir,heliv/visual",
    )
    p.add_argument("--no-control", action="store_true", help="do not run the control centre")
    p.add_argument("--exposure", type=float, default=0.0, help="s; > 0 adds motion blur")
    p.add_argument("--replay", default=None, metavar="VIDEO|DIR", help="publish a recording")
    p.add_argument("--poses", default=None, metavar="CSV", help="pose log of --replay")
    p.add_argument("--camera", default=None, metavar="TOML", help="intrinsics of --replay")
    p.add_argument("--uav", default="heliv", help="vehicle name of --replay")
    p.add_argument("--cam", default=None, help="camera name of --replay (default: its kind)")
    p.add_argument("--quality", type=int, default=75, help="JPEG quality of --replay")
    p.add_argument("--fps", type=float, default=None, help="frame rate of a --replay folder")
    p.add_argument("--sweep", action="store_true", help="offline fire-sensor sweep and exit")
    p.add_argument("--list", action="store_true", help="list the built-in scenarios and exit")
    p.set_defaults(func=run)


def _cameras(spec: str) -> bool | set[str]:
    if spec == "all":
        return True
    if spec == "none":
        return False
    return {c.strip() for c in spec.split(",") if c.strip()}


def _sweep(args: argparse.Namespace) -> int:
    import numpy as np

    from uav_sim.control_centre import ControlCentre
    from uav_sim.world import World

    w = World(args.scenario, seed=args.seed, cameras=False)
    s = w.scenario
    cc = ControlCentre.for_scenario(s, w.ground_height)
    for v in w.vehicles.values():
        cc.on_pose(v.pose(0.0))
    for task in cc.start(0.0):
        w.set_task(task)
    searcher = cc.searcher
    readings = []
    while w.t < 7200 and not w.vehicles[searcher].task_done:
        out = w.step(2.0)
        for p in out.poses:
            for task in cc.on_pose(p):  # revisits, resumed search, sweep end
                w.set_task(task)
        readings += out.readings
    det = [r for r in readings if r.detection]
    print(f"{s.name}: {len(readings)} fire-sensor readings in {w.t:.0f} s, {len(det)} detections")
    try:
        from dacle.grid import FireGrid
    except ImportError:
        return 0
    a = s.area
    rows, cols = int(round(a.n_max - a.n_min)), int(round(a.e_max - a.e_min))
    e, n = np.meshgrid(a.e_min + np.arange(cols) + 0.5, a.n_min + np.arange(rows) + 0.5)
    grid = FireGrid(origin=(a.e_min, a.n_min), shape=(rows, cols), heights=w.dem.height(e, n))
    for r in readings:
        grid.update(r)
    fires = w.fire_positions()
    alarms = grid.alarms(w.t)
    print(f"grid alarms: {len(alarms)}")
    for al in alarms:
        d = np.min(np.linalg.norm(fires[:, :2] - al.position[:2], axis=1)) if len(fires) else np.inf
        std = np.sqrt(np.diag(al.cov))
        print(
            f"  alarm {al.id}: E {al.position[0]:7.1f} N {al.position[1]:7.1f} "
            f"U {al.position[2]:6.1f}  std {np.round(std, 1)}  p={al.p:.2f}  "
            f"{'FIRE' if d < 15 else 'false'} ({d:.0f} m from the nearest fire)"
        )
    return 0


def run(args: argparse.Namespace) -> int:
    from uav_sim.scenario import ScenarioError, builtin_scenarios

    if args.list:
        print("\n".join(builtin_scenarios()))
        return 0
    from uav_sim.recorded import RecordingError

    try:
        if args.sweep:
            return _sweep(args)
        if args.replay:
            return _replay(args)
        return _run_nodes(args)
    except (ScenarioError, RecordingError) as exc:
        raise UsageError(str(exc)) from exc


def _replay(args: argparse.Namespace) -> int:
    from blackboard import Blackboard, Channel
    from comets_core import keys
    from comets_core.camera_file import load_camera
    from comets_core.config import ConfigError
    from deploy.errors import UsageError
    from uav_sim.recorded import RecordedFrames, RecordingError

    if not (args.poses and args.camera):
        raise RecordingError("--replay needs --poses CSV and --camera TOML")
    try:
        camera = load_camera(args.camera)
    except ConfigError as exc:
        raise UsageError(str(exc)) from None
    frames = RecordedFrames(
        args.replay,
        args.poses,
        camera,
        uav=args.uav,
        cam=args.cam,
        quality=args.quality,
        fps=args.fps,
    )
    mission = args.mission or "lousa"
    speed = None if args.lockstep else args.speed
    n = 0
    with (
        Blackboard.open(
            mission,
            args.uav,
            mode=args.mode,
            connect=tuple(args.connect),
            config_file=args.zenoh_config,
        ) as bb,
        Blackboard.open(
            mission,
            args.node,
            mode=args.mode,
            connect=tuple(args.connect),
            config_file=args.zenoh_config,
        ) as clock,
    ):
        start_wall, start_t = time.monotonic(), None
        for frame in frames:
            if start_t is None:
                start_t = frame.t
            if speed is not None:
                delay = start_wall + (frame.t - start_t) / speed - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            bb.write(keys.uav_pose(frame.uav), frame.pose.to_dict(), Channel.TELEMETRY)
            bb.write(keys.uav_frame(frame.uav, frame.cam), frame.to_dict(), Channel.BULK)
            clock.write(keys.CLOCK, {"t": frame.t, "speed": speed or 0.0}, Channel.TELEMETRY)
            n += 1
            if args.duration is not None and frame.t - start_t >= args.duration:
                break
    print(f"replayed {n} frames of {args.replay} as {args.uav}/{frames.cam}")
    return 0


def _run_nodes(args: argparse.Namespace) -> int:
    from blackboard import Blackboard
    from uav_sim.control_centre import ControlCentre
    from uav_sim.node import ControlCentreNode, SimulationNode
    from uav_sim.world import World

    world = World(
        args.scenario, seed=args.seed, cameras=_cameras(args.cameras), exposure=args.exposure
    )
    s = world.scenario
    mission = args.mission or s.name

    def open_node(name: str) -> Blackboard:
        return Blackboard.open(
            mission,
            name,
            mode=args.mode,
            connect=tuple(args.connect),
            config_file=args.zenoh_config,
        )

    boards = {name: open_node(name) for name in world.vehicles}
    clock = open_node(args.node)
    sim = SimulationNode(world, boards, clock, speed=None if args.lockstep else args.speed)
    control = None
    if not args.no_control:
        centre = ControlCentre.for_scenario(s, world.ground_height)
        for v in world.vehicles.values():
            centre.on_pose(v.pose(0.0))
        control = ControlCentreNode(open_node("control"), centre)
    stop = stop_on_signals()
    sim.start()
    if control is not None:
        control.start()
    try:
        while not stop.is_set():
            if args.duration is not None and world.t >= args.duration:
                break
            time.sleep(0.1)
    finally:
        if control is not None:
            control.stop()
            control.bb.close()
        sim.stop()
        for bb in list(sim.boards.values()) + [clock]:
            bb.close()
    print(f"simulated {world.t:.1f} s; published {sim.published}")
    return 0
