"""``comets dacle``: run the DACLE node on the blackboard, or replay the §5 story offline.

    comets dacle --mission lousa --connect tcp/127.0.0.1:7447 --state-dir /var/lib/dacle
    comets dacle --scenario lousa --connect ...   # grid over the scenario's area, its DEM
    comets dacle --story            # the paper's §5 story through DacleCore, no network

Configuration (``--config FILE.toml``) maps onto :class:`dacle.core.DacleConfig`; angles in the
file are in degrees where the key ends in ``_deg`` (``tracker.look_min_angle_deg``).
"""

from __future__ import annotations

import argparse
import json
import math

from deploy.stop_signals import stop_on_signals


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("dacle", help="run the DACLE node (alarm detection and fusion)")
    p.add_argument("--mission", default="lousa", help="mission name (key prefix comets/<m>/)")
    p.add_argument("--node", default="dacle", help="blackboard node name")
    p.add_argument(
        "--mode", default="client", choices=("peer", "client", "router"), help="Zenoh mode"
    )
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT")
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT")
    p.add_argument("--zenoh-config", default=None, metavar="FILE", help="Zenoh json5 file")
    p.add_argument("--config", default=None, metavar="FILE", help="DACLE TOML configuration")
    p.add_argument(
        "--scenario",
        default=None,
        metavar="NAME|FILE",
        help="take the fire grid's area (1 m cells) and the DEM from this scenario "
        "(default: none; --config and --dem override its parts)",
    )
    p.add_argument("--dem", default=None, metavar="FILE", help="DEM (.npz or .asc)")
    p.add_argument("--state-dir", default=None, metavar="DIR", help="journal + snapshots")
    p.add_argument("--known-uav", action="append", default=None, metavar="NAME")
    p.add_argument("--no-fsync", action="store_true", help="do not fsync the journal")
    p.add_argument("--story", action="store_true", help="replay the §5 story offline and exit")
    p.add_argument("--seed", type=int, default=0, help="seed of --story")
    p.add_argument(
        "--figure", default=None, metavar="PNG", help="with --story: Figure 17 (σ and p vs time)"
    )
    p.set_defaults(func=run)


def _load_config(path: str | None, known: list[str] | None, defaults: dict | None = None):
    """The :class:`dacle.core.DacleConfig` of ``--config`` (a ``[dacle]`` table, or the whole
    file) and ``--known-uav``, over ``defaults`` (keys the file does not set, e.g. the grid of
    ``--scenario``); :class:`deploy.errors.UsageError` names the file, table and key."""
    import dataclasses

    from comets_core.config import ConfigError, read_toml
    from dacle.core import DacleConfig
    from dacle.tracker import TrackerConfig
    from deploy.errors import UsageError

    table: dict = {}
    prefix = ""
    try:
        if path:
            doc = read_toml(path)
            prefix = "dacle" if "dacle" in doc else ""
            table = dict(doc["dacle"]) if prefix else doc
        tracker = table.get("tracker")
        if isinstance(tracker, dict):  # angles in degrees in the file: ``look_min_angle_deg``
            angles = {f.name for f in dataclasses.fields(TrackerConfig)}
            tracker = dict(tracker)
            for k in [k for k in tracker if k.endswith("_deg") and k[:-4] in angles]:
                value = tracker.pop(k)
                if isinstance(value, (int, float)) and not isinstance(value, bool):
                    value = math.radians(value)
                tracker[k[:-4]] = value
            table["tracker"] = tracker
        if known:
            table["known_uavs"] = known
        for key, value in (defaults or {}).items():
            table.setdefault(key, value)
        return DacleConfig.from_mapping(table, path or "--scenario", prefix)
    except ConfigError as exc:
        raise UsageError(f"bad configuration: {exc}") from None


def _story(args: argparse.Namespace, config) -> int:
    import numpy as np

    from comets_core.messages import Event
    from dacle.core import DacleCore
    from dacle.scenario import section5_story, story_records

    story = section5_story(args.seed)
    core = DacleCore(config, story.dem)
    outs = []
    for rec in story_records(story):
        outs += core.process(rec)
    outs += core.flush()
    for o in outs:
        if o.key == "dacle/events":
            e = Event.from_dict(o.value)
            print(
                f"t={e.t:7.1f}  {e.type:9s} alarm {e.alarm}  "
                f"at {np.round(e.position, 1)}  p={e.p:.3f}"
            )
    print("final alarms:")
    for a in core.tracker.alarms():
        std = np.sqrt(np.diag(a.cov))
        print(
            f"  {a.id}: {a.status:9s} p={a.p:.3f} at {np.round(a.position, 1)} "
            f"std {np.round(std, 2)} sources {', '.join(a.sources)}"
        )
    print(f"true fire at {story.fire}; hot spots at {[h.tolist() for h in story.hot_spots]}")
    if args.figure:
        _figure17(outs, story, args.figure)
        print(f"figure written to {args.figure}")
    return 0


def _figure17(outs, story, path: str) -> None:
    """Figure 17 of the paper: σ_E, σ_N, σ_U of the true alarm and p of every alarm vs time."""
    import numpy as np
    from matplotlib.figure import Figure  # the object API: no pyplot, no global backend

    from comets_core.messages import Alarm

    series: dict[int, list[Alarm]] = {}
    for o in outs:
        if o.key.startswith("dacle/alarms/"):
            a = Alarm.from_dict(o.value)
            series.setdefault(a.id, []).append(a)
    true_id = min(series, key=lambda i: np.linalg.norm(series[i][-1].position - story.fire))
    fig = Figure(figsize=(11, 4))
    left, right = fig.subplots(1, 2)
    ts = [a.t for a in series[true_id]]
    std = np.array([np.sqrt(np.diag(a.cov)) for a in series[true_id]])
    for k, name in enumerate(("Easting", "Northing", "Height")):
        left.plot(ts, std[:, k], label=name, drawstyle="steps-post")
    left.set(xlabel="time (s)", ylabel="standard deviation (m)", title=f"alarm {true_id}")
    left.legend()
    for i, s in sorted(series.items()):
        right.plot([a.t for a in s], [a.p for a in s], label=f"alarm {i}", drawstyle="steps-post")
    right.set(xlabel="time (s)", ylabel="p", ylim=(0, 1), title="alarm probabilities")
    right.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def _scenario(name: str):
    """The grid defaults and the DEM of ``--scenario`` (as the embedded mission has them)."""
    from deploy.errors import UsageError
    from deploy.nodes import dacle_config
    from uav_sim.scenario import ScenarioError, load_scenario
    from uav_sim.world import World

    try:
        world = World(load_scenario(name), cameras=False)
    except (ScenarioError, FileNotFoundError, ValueError) as exc:
        raise UsageError(f"--scenario {name}: {exc}") from None
    grid = dacle_config(world.scenario)
    defaults = {"grid_origin": list(grid.grid_origin), "grid_shape": list(grid.grid_shape)}
    return defaults, world.dem


def run(args: argparse.Namespace) -> int:
    from comets_core.dem import load_dem
    from deploy.errors import UsageError

    defaults, dem = _scenario(args.scenario) if args.scenario else ({}, None)
    config = _load_config(args.config, args.known_uav, defaults)
    if args.story:
        return _story(args, config)
    from blackboard import Blackboard
    from dacle.node import DacleNode

    if args.dem:
        try:
            dem = load_dem(args.dem)
        except (OSError, ValueError) as exc:
            raise UsageError(f"--dem {args.dem}: {exc}") from None
    done = stop_on_signals()
    with Blackboard.open(
        args.mission,
        args.node,
        mode=args.mode,
        connect=tuple(args.connect),
        listen=tuple(args.listen),
        config_file=args.zenoh_config,
    ) as bb:
        node = DacleNode(
            bb, config, dem=dem, state_dir=args.state_dir, fsync=not args.no_fsync
        ).start()
        where = "no DEM" if dem is None else f"DEM {dem.shape[1]}×{dem.shape[0]}"
        print(
            f"dacle: running on mission {args.mission!r}: grid {config.grid_shape[1]}×"
            f"{config.grid_shape[0]} cells from E, N {tuple(config.grid_origin)}, {where}",
            flush=True,
        )
        done.wait()
        node.stop()
        print(json.dumps(node.stats(), default=str), flush=True)
    return 0
