"""``comets node``: one mission node in this process, from its build to its stop.

A node watches the launcher's ``launch/stop`` record (stages in :mod:`deploy.launch`): ``at``
sets the mission time of the last step, ``vehicles`` stops a vehicle stepping (it answers on
``launch/stopped/sim-<uav>`` with its last step's time), ``all`` stops every node, which then
publishes its final blackboard counters on ``stats/<node>`` and exits. SIGINT/SIGTERM has the
effect of ``all``; a node launched by ``comets launch`` also dies with its launcher."""

from __future__ import annotations

import logging
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from blackboard.board import Board
from deploy.mission_file import MissionFile
from deploy.plan import plan
from deploy.supervise import PARENT_ENV

log = logging.getLogger(__name__)

#: The launcher's stop record (writer: the launcher's monitor node).
STOP_KEY = "launch/stop"
#: A vehicle's last step time once it stopped stepping (writer: its simulator node).
STOPPED_PREFIX = "launch/stopped"
#: Each node's final blackboard counters (writer: that node).
STATS_PREFIX = "stats"
#: Free-running: wall seconds a vehicle waits for its consumers before it starts anyway.
CONSUMER_TIMEOUT = 120.0


def _die_with_parent() -> None:
    """A launched node ends when its launcher does, even if the launcher is killed -9."""
    parent = os.environ.get(PARENT_ENV)
    if not parent or not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError) as exc:
        log.debug("no parent-death signal: %s", exc)
        return
    if str(os.getppid()) != parent:  # the launcher was already gone
        os.kill(os.getpid(), signal.SIGTERM)


def open_board(
    mission: str,
    name: str,
    *,
    connect: str | None,
    listen: str | None = None,
    config: str | Path | None = None,
    lossless: bool = False,
) -> Any:
    """A blackboard node, in the mode its Zenoh configuration file says (client without one);
    ``lossless`` for a lockstep node (:class:`blackboard.Blackboard`: nothing dropped)."""
    import json

    from blackboard import Blackboard
    from deploy import secure
    from deploy.zenoh_config import load_zenoh_config

    mode = "client"
    key_writers = None
    if config is not None:
        mode = json.loads(load_zenoh_config(config).get_json("mode")) or "peer"
        # the secure profile: a record's writer must be one the access control lets write its key
        key_writers = secure.load_key_writers(config)
    return Blackboard.open(
        mission,
        name,
        mode=mode,
        connect=(connect,) if connect else (),
        listen=(listen,) if listen else (),
        config_file=None if config is None else str(config),
        key_writers=key_writers,
        lossless=lossless,
    )


#: s a vehicle keeps its on-board router open after its own boards closed.
ROUTER_LINGER = 1.5


@dataclass
class NodeOptions:
    """What ``comets node`` takes."""

    kind: str
    scenario: str = "lousa"
    seed: int | None = None
    mission: str = "lousa"
    connect: str | None = None
    listen: str | None = None
    config: str | None = None
    out: Path | None = None
    speed: float | None = None
    step: float = 1.0
    clock: bool = False
    realtime: bool = False  # free-running (deploy.nodes): nobody waits for the lockstep
    local_router: str | None = None  # vehicles: the on-board router's endpoint (docs/deploy.md)
    on_board: tuple[str, ...] = ()  # vehicles: cameras whose AIIP runs on board (no channel)
    observe_time: float | None = None  # control: s each confirmed fire is orbited


class NodeProcess:
    """Builds one node (:class:`NodeOptions`), runs it until stopped, then shuts it down."""

    def __init__(self, opts: NodeOptions) -> None:
        from uav_sim.scenario import load_scenario

        self.opts = opts
        self.scenario = load_scenario(opts.scenario)
        if opts.observe_time is not None:  # the mission's, for the observation round
            self.scenario = replace(self.scenario, observe_dwell=float(opts.observe_time))
        self.seed = self.scenario.seed if opts.seed is None else int(opts.seed)
        vehicles = [v.name for v in self.scenario.vehicles]
        specs = {s.name for s in plan(MissionFile(Path("-"), "-", opts.scenario), self.scenario)}
        if opts.kind not in specs:
            raise ValueError(
                f"unknown node {opts.kind!r} for scenario {self.scenario.name!r}; "
                f"nodes: {', '.join(sorted(specs))}"
            )
        self.uav = opts.kind[4:] if opts.kind.startswith("sim-") else None
        assert self.uav is None or self.uav in vehicles
        self.vehicles_stop = threading.Event()
        self.all_stop = threading.Event()
        #: the last SIGINT/SIGTERM, set by the signal handler: :meth:`wait` stops on it. The
        #: handler takes no lock, since it runs in the main thread between two bytecodes, maybe
        #: inside ``all_stop.wait``'s own lock (``Event.set`` there hung a node for good)
        self.signalled: int | None = None
        self.boards: dict[str, Any] = {}
        self._node: Any = None
        self._router: Any = None  # the vehicle's on-board router session

    def request_stop(self, stage: str = "all") -> None:
        self.vehicles_stop.set()
        if stage == "all":
            self.all_stop.set()

    def _on_stop(self, rec: Any) -> None:
        stage = rec.value.get("stage") if isinstance(rec.value, dict) else None
        if stage == "at":  # the mission ends at this mission time: no step beyond it
            t = rec.value.get("t")
            if self.uav is not None and self._node is not None and isinstance(t, (int, float)):
                self._node.stop_at = float(t)
            return
        if stage in ("vehicles", "all"):
            log.info("%s: stop requested (%s)", self.opts.kind, stage)
            self.request_stop(stage)

    def _open(self, name: str) -> Any:
        o = self.opts
        connect = o.connect
        if self.uav is not None and o.local_router:
            connect = self._open_router()
        bb = open_board(
            o.mission,
            name,
            connect=connect,
            listen=o.listen,
            config=o.config,
            lossless=not o.realtime,  # lockstep: a seeded run reproduces (deploy.nodes)
        )
        self.boards[name] = bb
        return bb

    def _open_router(self) -> str:
        """The vehicle's on-board router (``deploy/zenoh/uav-router.json5``) on
        ``--local-router``, connected to the mission router through ``--connect``: the
        vehicle's boards and its on-board AIIPs are its clients. It is a Zenoh client with a
        south-region gateway, not a router (the config file says why)."""
        o = self.opts
        assert o.local_router is not None
        if self._router is None:
            import zenoh

            from blackboard.config import build_config
            from deploy.node_commands import UAV_ROUTER_CONFIG

            connect = [o.connect] if o.connect else []
            conf, _ = build_config(
                "client", connect, [o.local_router], config_file=UAV_ROUTER_CONFIG
            )
            self._router = zenoh.open(conf)
        return o.local_router

    def start(self) -> NodeProcess:
        from deploy import nodes

        o = self.opts
        world = nodes.make_world(
            self.scenario,
            self.seed,
            vehicles={self.uav} if self.uav else set(),
            lockstep=not o.realtime,
        )
        topo = nodes.Topology.per_vehicle(world)
        kind = o.kind
        if self.uav is not None:
            vehicle_bb = self._open(self.uav)
            sim_bb = self._open(kind)
            self._node = nodes.build_simulation(
                world,
                {self.uav: vehicle_bb},
                sim_bb,
                kind,
                speed=o.speed,
                step=o.step,
                write_clock=o.clock,
                lockstep=not o.realtime,
                on_board={(self.uav, cam) for cam in o.on_board},
            )
        elif kind == nodes.DACLE:
            state = None if o.out is None else Path(o.out) / "dacle_state"
            self._node = nodes.build_dacle(
                self._open(kind), world, topo, state, lockstep=not o.realtime
            )
        elif kind == nodes.CONTROL:
            self._node = nodes.build_control(self._open(kind), world, topo, lockstep=not o.realtime)
        else:
            uav, cam = next((u, c) for u, c in topo.cameras if nodes.aiip_name(u, c) == kind)
            self._node = nodes.build_aiip(
                self._open(kind), world, topo, uav, cam, lockstep=not o.realtime
            )
        first = next(iter(self.boards.values()))
        first.watch(STOP_KEY, self._on_stop)
        if o.realtime and self.uav is not None:
            self._wait_for_consumers(first, nodes, topo)
        self._node.start()
        log.info("%s: running (mission %s, seed %d)", kind, o.mission, self.seed)
        return self

    def _wait_for_consumers(self, bb: Board, nodes: Any, topo: Any) -> None:
        """Free-running, nobody waits once the world moves: a vehicle starts only when DACLE,
        the control centre and its AIIPs are there (the lockstep's first step does the same)."""
        want = {nodes.DACLE, nodes.CONTROL} | {
            nodes.aiip_name(u, c) for u, c in topo.cameras if u == self.uav
        }
        deadline = time.monotonic() + CONSUMER_TIMEOUT
        while not want <= bb.nodes() and time.monotonic() < deadline:
            if self.all_stop.wait(0.1):
                return
        if not want <= bb.nodes():
            log.warning("%s: starting without %s", self.opts.kind, sorted(want - bb.nodes()))

    def wait(self) -> None:
        """Run until ``launch/stop`` says ``all`` (or :meth:`request_stop`)."""
        while not self.all_stop.wait(0.2):
            if self.signalled is not None:
                log.info("%s: signal %d", self.opts.kind, self.signalled)
                self.request_stop("all")
                break
            if self.uav is not None and self.vehicles_stop.is_set() and self._node is not None:
                self._node.halt()  # no new step; the others finish the last one
                self.vehicles_stop.clear()
                self._report_stopped()

    def _report_stopped(self) -> None:
        """A vehicle tells the launcher the mission time of its last step."""
        from blackboard import Channel

        bb = self.boards[self.opts.kind]
        t = float(self._node.world.t)
        bb.write(f"{STOPPED_PREFIX}/{self.opts.kind}", {"t": t}, Channel.CONTROL)
        log.info("%s: stopped stepping at t=%.1f s", self.opts.kind, t)

    def close(self, linger: float = 0.5) -> None:
        """Stop the node, publish each board's final counters, close the boards."""
        from blackboard import Channel

        if self._node is not None:
            try:
                self._node.stop()
            except Exception:  # noqa: BLE001 - the counters and the close must still happen
                log.exception("%s: stop failed", self.opts.kind)
        from deploy.delivery import final_counters

        for name, bb in self.boards.items():
            try:
                # the node's own counters too (an AIIP's frames, what DACLE fused), and the
                # ledger: summary.json's expected/lost
                own = self._node if name == self.opts.kind else None
                stats = final_counters(bb, own)
                bb.write(f"{STATS_PREFIX}/{name}", stats, Channel.CONTROL)
            except Exception as exc:  # noqa: BLE001
                log.warning("%s: could not publish stats: %s", name, exc)
        time.sleep(linger)  # let the last records leave before the session closes
        for bb in self.boards.values():
            bb.close()
        self.boards.clear()
        if self._router is not None:
            # the on-board AIIPs stop at the same time: their final counters go through here
            time.sleep(ROUTER_LINGER)
            self._router.close()
            self._router = None


def run_node(opts: NodeOptions) -> int:
    """``comets node``: build, run until stopped (``launch/stop``, SIGINT, SIGTERM), close."""
    _die_with_parent()
    proc = NodeProcess(opts)

    started = False

    def on_signal(signum: int, _frame: Any) -> None:
        proc.signalled = signum  # no lock here (NodeProcess.signalled); wait() acts on it
        if not started:  # e.g. waiting for a router that is gone: give up at once
            raise KeyboardInterrupt

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    try:
        proc.start()
        started = True
        proc.wait()
    except KeyboardInterrupt:
        log.info("%s: interrupted while starting", opts.kind)
        return 130
    finally:
        proc.close(linger=0.5 if started else 0.0)
    log.info("%s: stopped", opts.kind)
    return 0
