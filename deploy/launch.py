"""``comets launch`` and ``comets node``: the mission with every node its own OS process.

The same node factories, node names and keys as the embedded mission (:mod:`deploy.nodes`,
:mod:`deploy.mission`); only the process boundaries move. One vehicle process per UAV runs the
vehicle's blackboard node ``<uav>`` (writer of its slots) and its lockstep simulator node
``sim-<uav>`` (:meth:`deploy.nodes.Topology.per_vehicle`); one process per AIIP, one for DACLE,
one for the control centre. The launcher hosts the Zenoh router and a passive monitor node
(:class:`deploy.monitor.MissionMonitor` + :class:`deploy.recording.McapRecorder`) and writes
the same ``summary.json`` and report as ``comets mission``.

Shutdown goes through the blackboard, so it works the same across processes, namespaces and
hosts. The mission's end is a mission time (:meth:`deploy.monitor.MissionMonitor.supervise`):
``launch/stop`` = ``{"stage": "at", "t": T}`` makes every vehicle stop stepping at ``T``, so the
same seed ends on the same step. Then the monitor writes ``{"stage": "vehicles"}`` (every
vehicle stops stepping, as ``sim.stop()`` in :meth:`deploy.mission.Mission.run`, and answers on
``launch/stopped/sim-<uav>`` with its last step's time), waits until DACLE and the control
centre completed that step, then ``{"stage": "all"}``: every node stops, publishes its final
blackboard counters on ``stats/<node>`` (what ``summary.json``'s ``messages`` sums) and exits.
SIGINT/SIGTERM on a node has the effect of ``"all"``.

``--hosts netns`` puts each host in its own network namespace (:mod:`deploy.netns`);
``--role`` runs one host's part of a multi-host deployment (``router``: the router, monitor and
outputs; ``ground`` or a vehicle: that host's nodes), as ``compose.yaml`` does.

Mission files (``deploy/missions/*.toml``, format in docs/deploy.md) name the scenario and say
where each AIIP runs (``on_board``: in the vehicle's host, or on the ground station).
"""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomllib

log = logging.getLogger(__name__)

#: The launcher's stop record (writer: the launcher's monitor node).
STOP_KEY = "launch/stop"
#: A vehicle's last step time once it stopped stepping (writer: its simulator node).
STOPPED_PREFIX = "launch/stopped"
#: Each node's final blackboard counters (writer: that node).
STATS_PREFIX = "stats"
GROUND = "ground"
ROUTER = "router"
ZENOH_DIR = Path(__file__).resolve().parent / "zenoh"
ROUTER_CONFIG = ZENOH_DIR / "router.json5"
GROUND_CONFIG = ZENOH_DIR / "ground-peer.json5"
UAV_CONFIG = ZENOH_DIR / "uav-client.json5"
DEFAULT_PORT = 7447
#: ``MissionMonitor.supervise``'s answer when a node is gone (the run is then incomplete).
NODE_LOST = "a node stopped"
#: Environment variable set for launched nodes: the launcher's pid (they die with it).
PARENT_ENV = "COMETS_LAUNCHER_PID"


class MissionFileError(ValueError):
    """A mission file that cannot be used (the message names the file and the field)."""


# ----------------------------------------------------------------------------- mission file


@dataclass(frozen=True)
class MissionFile:
    """A parsed mission file (docs/deploy.md)."""

    path: Path
    name: str
    scenario: str  # built-in name or an absolute scenario path
    seed: int | None = None
    observe_time: float = 60.0
    max_time: float = 1800.0
    speed: float | None = None
    step: float = 1.0
    on_board: dict[tuple[str, str], bool] = field(default_factory=dict)


def load_mission_file(path: str | Path) -> MissionFile:
    """Read a mission file; :class:`MissionFileError` names what is wrong."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text())
    except OSError as exc:
        raise MissionFileError(f"cannot read mission file {path}: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise MissionFileError(f"{path}: not valid TOML ({exc})") from None
    m = doc.get("mission")
    if not isinstance(m, dict):
        raise MissionFileError(f"{path}: missing [mission] table")
    unknown = set(doc) - {"mission", "aiip"}
    if unknown:
        raise MissionFileError(f"{path}: unknown table(s) {', '.join(sorted(unknown))}")
    known = {"name", "scenario", "seed", "observe_time", "max_time", "speed", "step"}
    if set(m) - known:
        raise MissionFileError(
            f"{path}: unknown [mission] key(s) {', '.join(sorted(set(m) - known))}"
        )

    def number(key: str, default: float | None, *, positive: bool = True) -> float | None:
        v = m.get(key, default)
        if v is None:
            return None
        if isinstance(v, bool) or not isinstance(v, (int, float)) or (positive and not v > 0):
            raise MissionFileError(f"{path}: [mission] {key} must be a positive number, got {v!r}")
        return float(v)

    name = m.get("name", path.stem)
    if not isinstance(name, str) or not name or any(c in name for c in "/*?#$ "):
        raise MissionFileError(f"{path}: [mission] name must be a plain word, got {name!r}")
    scenario = m.get("scenario")
    if not isinstance(scenario, str) or not scenario:
        raise MissionFileError(f"{path}: [mission] scenario (name or TOML path) is required")
    if scenario.endswith(".toml"):
        sp = Path(scenario)
        scenario = str(sp if sp.is_absolute() else (path.parent / sp).resolve())
    seed = m.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
        raise MissionFileError(f"{path}: [mission] seed must be an integer, got {seed!r}")
    on_board: dict[tuple[str, str], bool] = {}
    aiips = doc.get("aiip", [])
    if not isinstance(aiips, list):
        raise MissionFileError(f"{path}: aiip must be an array of tables ([[aiip]])")
    for i, a in enumerate(aiips):
        where = f"{path}: [[aiip]] #{i + 1}"
        if not isinstance(a, dict) or set(a) - {"uav", "cam", "on_board"}:
            raise MissionFileError(f"{where}: takes uav, cam and on_board only")
        uav, cam, ob = a.get("uav"), a.get("cam"), a.get("on_board", False)
        if not isinstance(uav, str) or not isinstance(cam, str):
            raise MissionFileError(f"{where}: uav and cam must be strings")
        if not isinstance(ob, bool):
            raise MissionFileError(f"{where}: on_board must be true or false, got {ob!r}")
        if (uav, cam) in on_board:
            raise MissionFileError(f"{where}: {uav}/{cam} is listed twice")
        on_board[(uav, cam)] = ob
    return MissionFile(
        path=path.resolve(),
        name=name,
        scenario=scenario,
        seed=seed,
        observe_time=number("observe_time", 60.0),
        max_time=number("max_time", 1800.0),
        speed=number("speed", None),
        step=number("step", 1.0),
        on_board=on_board,
    )


# ----------------------------------------------------------------------------- plan


@dataclass(frozen=True)
class NodeSpec:
    """One node process of the mission: its name (``comets node`` KIND) and its host."""

    name: str
    host: str  # GROUND or a vehicle name
    clock: bool = False  # the one vehicle process that writes the mission clock

    @property
    def boards(self) -> tuple[str, ...]:
        """The blackboard node names this process opens."""
        if self.name.startswith("sim-"):
            return (self.name[4:], self.name)
        return (self.name,)

    @property
    def is_vehicle(self) -> bool:
        return self.name.startswith("sim-")


def plan(mission: MissionFile, scenario: Any) -> list[NodeSpec]:
    """Every node process of ``mission`` (vehicles first, then AIIPs, DACLE, control centre).

    Raises :class:`MissionFileError` for an ``[[aiip]]`` that names no fire camera of the
    scenario.
    """
    from deploy import nodes

    vehicles = [v.name for v in scenario.vehicles]
    cameras = [(u, c) for u, c in nodes.FIRE_CAMERAS if u in vehicles]
    for uav, cam in mission.on_board:
        if (uav, cam) not in cameras:
            have = ", ".join(f"{u}/{c}" for u, c in cameras) or "none"
            raise MissionFileError(
                f"{mission.path}: [[aiip]] {uav}/{cam} is not a fire camera of scenario "
                f"{scenario.name!r} (cameras: {have})"
            )
    specs = [NodeSpec(f"sim-{uav}", uav, clock=i == 0) for i, uav in enumerate(vehicles)]
    for uav, cam in cameras:
        host = uav if mission.on_board.get((uav, cam), False) else GROUND
        specs.append(NodeSpec(nodes.aiip_name(uav, cam), host))
    specs += [NodeSpec(nodes.DACLE, GROUND), NodeSpec(nodes.CONTROL, GROUND)]
    return specs


def hosts_of(specs: Sequence[NodeSpec]) -> list[str]:
    """The hosts of a plan: the ground station, then each vehicle."""
    out = [GROUND]
    for s in specs:
        if s.host not in out:
            out.append(s.host)
    return out


def config_for(spec: NodeSpec) -> Path:
    """The Zenoh configuration of a node: vehicles are clients, the ground station peers."""
    return GROUND_CONFIG if spec.host == GROUND else UAV_CONFIG


def node_command(
    spec: NodeSpec,
    *,
    scenario: str,
    seed: int,
    mission: str,
    connect: str,
    out: str | Path | None = None,
    speed: float | None = None,
    step: float = 1.0,
    listen: str | None = None,
    config: str | Path | None = None,
) -> list[str]:
    """``comets node ...`` for one node (what the launcher runs)."""
    cmd = ["comets", "node", spec.name, "--scenario", str(scenario), "--seed", str(seed)]
    cmd += ["--mission", mission, "--connect", connect]
    cmd += ["--config", str(config if config is not None else config_for(spec))]
    if listen:
        cmd += ["--listen", listen]
    if out is not None and spec.name == "dacle":
        cmd += ["--out", str(out)]
    if spec.is_vehicle:
        if speed is not None:
            cmd += ["--speed", repr(float(speed))]
        cmd += ["--step", repr(float(step))]
        if spec.clock:
            cmd.append("--clock")
    return cmd


def role_command(
    mission_path: str,
    role: str,
    *,
    mission: str,
    seed: int,
    connect: str = f"tcp/router:{DEFAULT_PORT}",
    listen: str = f"tcp/0.0.0.0:{DEFAULT_PORT}",
    out: str = "/runs",
) -> list[str]:
    """``comets launch MISSION --role ROLE ...``: one host's part of a multi-host deployment
    (the command of its compose service, docs/deploy.md)."""
    cmd = ["comets", "launch", mission_path, "--role", role, "--mission", mission]
    cmd += ["--seed", str(seed), "--out", out]
    cmd += ["--listen", listen] if role == ROUTER else ["--connect", connect]
    return cmd


# ----------------------------------------------------------------------------- one node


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
) -> Any:
    """A blackboard node, in the mode its Zenoh configuration file says (client without one)."""
    import json

    import zenoh

    from blackboard import Blackboard

    mode = "client"
    if config is not None:
        mode = json.loads(zenoh.Config.from_file(str(config)).get_json("mode"))
    return Blackboard.open(
        mission,
        name,
        mode=mode,
        connect=(connect,) if connect else (),
        listen=(listen,) if listen else (),
        config_file=None if config is None else str(config),
    )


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


class NodeProcess:
    """Builds one node (:class:`NodeOptions`), runs it until stopped, then shuts it down."""

    def __init__(self, opts: NodeOptions) -> None:
        from uav_sim.scenario import load_scenario

        self.opts = opts
        self.scenario = load_scenario(opts.scenario)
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
        self.boards: dict[str, Any] = {}
        self._node: Any = None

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
        bb = open_board(o.mission, name, connect=o.connect, listen=o.listen, config=o.config)
        self.boards[name] = bb
        return bb

    def start(self) -> NodeProcess:
        from deploy import nodes

        o = self.opts
        world = nodes.make_world(
            self.scenario, self.seed, vehicles={self.uav} if self.uav else set()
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
            )
        elif kind == nodes.DACLE:
            state = None if o.out is None else Path(o.out) / "dacle_state"
            self._node = nodes.build_dacle(self._open(kind), world, topo, state)
        elif kind == nodes.CONTROL:
            self._node = nodes.build_control(self._open(kind), world, topo)
        else:
            uav, cam = next((u, c) for u, c in topo.cameras if nodes.aiip_name(u, c) == kind)
            self._node = nodes.build_aiip(self._open(kind), world, topo, uav, cam)
        first = next(iter(self.boards.values()))
        first.watch(STOP_KEY, self._on_stop)
        self._node.start()
        log.info("%s: running (mission %s, seed %d)", kind, o.mission, self.seed)
        return self

    def wait(self) -> None:
        """Run until ``launch/stop`` says ``all`` (or :meth:`request_stop`)."""
        while not self.all_stop.wait(0.2):
            if self.uav is not None and self.vehicles_stop.is_set() and self._node is not None:
                self._node.stop()  # no new step; the others finish the last one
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
        for name, bb in self.boards.items():
            try:
                bb.write(f"{STATS_PREFIX}/{name}", bb.stats(), Channel.CONTROL)
            except Exception as exc:  # noqa: BLE001
                log.warning("%s: could not publish stats: %s", name, exc)
        time.sleep(linger)  # let the last records leave before the session closes
        for bb in self.boards.values():
            bb.close()
        self.boards.clear()


def run_node(opts: NodeOptions) -> int:
    """``comets node``: build, run until stopped (``launch/stop``, SIGINT, SIGTERM), close."""
    _die_with_parent()
    proc = NodeProcess(opts)

    started = False

    def on_signal(signum: int, _frame: Any) -> None:
        log.info("%s: signal %d", opts.kind, signum)
        proc.request_stop("all")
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


# ----------------------------------------------------------------------------- processes


def _python_command(cmd: Sequence[str]) -> list[str]:
    """``comets ...`` as this interpreter's ``python -m deploy ...`` (no PATH needed)."""
    if cmd and cmd[0] == "comets":
        return [sys.executable, "-m", "deploy", *cmd[1:]]
    return list(cmd)


@dataclass
class Child:
    name: str
    proc: subprocess.Popen
    log_path: Path | None = None

    def alive(self) -> bool:
        return self.proc.poll() is None


def spawn(
    name: str, cmd: Sequence[str], *, log_path: Path | None, wrap: Sequence[str] = ()
) -> Child:
    """Start one node process (its own session: the terminal's Ctrl-C reaches the launcher
    only, which stops the nodes in order)."""
    env = dict(os.environ, **{PARENT_ENV: str(os.getpid()), "PYTHONUNBUFFERED": "1"})
    argv = [*wrap, *_python_command(cmd)]
    stream: Any = None
    if log_path is not None:
        log_path.parent.mkdir(parents=True, exist_ok=True)
        stream = open(log_path, "ab")  # noqa: SIM115 - the child holds it; closed below
        stream.write(f"$ {' '.join(argv)}\n".encode())
        stream.flush()
    try:
        proc = subprocess.Popen(
            argv,
            stdin=subprocess.DEVNULL,
            stdout=stream,
            stderr=subprocess.STDOUT if stream is not None else None,
            env=env,
            start_new_session=True,
        )
    finally:
        if stream is not None:
            stream.close()
    return Child(name, proc, log_path)


def stop_children(children: Sequence[Child], *, grace: float = 5.0) -> None:
    """SIGTERM the live children, wait ``grace`` s, SIGKILL the rest, reap everything."""
    for c in children:
        if c.alive():
            try:
                c.proc.send_signal(signal.SIGTERM)
            except ProcessLookupError:
                pass
    deadline = time.monotonic() + grace
    for c in children:
        try:
            c.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            log.warning("node %s did not stop within %.0f s: killed", c.name, grace)
            c.proc.kill()
            c.proc.wait()


# ----------------------------------------------------------------------------- launcher


@dataclass
class LaunchOptions:
    """What ``comets launch`` takes."""

    mission_file: Path
    hosts: str = "local"  # local | netns
    role: str | None = None  # None: everything here; ROUTER, GROUND or a vehicle name
    seed: int | None = None
    out: Path | None = None
    speed: float | None = None
    mission: str | None = None  # blackboard mission name (default: unique per run)
    connect: str | None = None  # role ground/vehicle: the router
    listen: str | None = None  # the router's endpoint
    join_timeout: float = 180.0
    link_delay_ms: float | None = None  # netns: air-link one-way delay
    link_rate_mbit: float | None = None  # netns: air-link rate
    report: bool = True
    progress: Callable[[str], None] | None = print


class Launcher:
    """One run of a mission file with every node its own process (module docstring)."""

    def __init__(self, options: LaunchOptions) -> None:
        from deploy.mission import default_out_dir
        from uav_sim.scenario import load_scenario

        if options.hosts not in ("local", "netns"):
            raise ValueError(f"--hosts must be local or netns, got {options.hosts!r}")
        shaped = options.link_delay_ms is not None or options.link_rate_mbit is not None
        if shaped and options.hosts != "netns":
            raise ValueError("--link-delay and --link-rate need --hosts netns")
        self.opts = options
        self.mission_file = load_mission_file(options.mission_file)
        self.scenario = load_scenario(self.mission_file.scenario)
        mf = self.mission_file
        seed = options.seed if options.seed is not None else mf.seed
        self.seed = int(self.scenario.seed if seed is None else seed)
        self.speed = options.speed if options.speed is not None else mf.speed
        self.specs = plan(mf, self.scenario)
        self.out = Path(options.out) if options.out else default_out_dir(mf.name, self.seed)
        roles = [ROUTER, *hosts_of(self.specs)]
        if options.role is not None and options.role not in roles:
            raise ValueError(f"--role must be one of {', '.join(roles)}, got {options.role!r}")
        self.children: list[Child] = []
        self.monitor: Any = None
        self.stats: dict[str, dict[str, Any]] = {}
        self.stopped: dict[str, float] = {}
        self._stats_lock = threading.Lock()

    # -- one host's part (multi-host deployments) ------------------------------------------
    def run_role(self) -> int:
        """Run the nodes of one host (``--role ground|<uav>``) until they end; 0 if all end
        cleanly. The router role is :meth:`run` without starting any node."""
        role = self.opts.role
        if role == ROUTER:
            self.run()
            return 0
        if not self.opts.mission or not self.opts.connect:
            raise ValueError(f"--role {role} needs --mission and --connect (the router)")
        for name, cmd in self.role_commands(role, self.opts.connect, self.opts.mission):
            self.children.append(spawn(name, cmd, log_path=None))
        try:
            codes = [c.proc.wait() for c in self.children]
        except KeyboardInterrupt:
            stop_children(self.children)
            raise
        return 0 if all(c == 0 for c in codes) else 1

    def role_commands(self, role: str, connect: str, mission: str) -> list[tuple[str, list[str]]]:
        """``(node, command)`` of every node ``--role ROLE`` starts on its host."""
        return [
            (s.name, self._command(s, connect, mission, None)) for s in self.specs if s.host == role
        ]

    def _command(self, spec: NodeSpec, connect: str, mission: str, listen: str | None) -> list[str]:
        return node_command(
            spec,
            scenario=self.mission_file.scenario,
            seed=self.seed,
            mission=mission,
            connect=connect,
            out=self.out,
            speed=self.speed,
            step=self.mission_file.step,
            listen=listen,
        )

    # -- the whole mission -----------------------------------------------------------------
    def _on_stats(self, rec: Any) -> None:
        if isinstance(rec.value, dict):
            with self._stats_lock:
                self.stats[rec.key.rsplit("/", 1)[-1]] = rec.value

    def _on_stopped(self, rec: Any) -> None:
        t = rec.value.get("t") if isinstance(rec.value, dict) else None
        if isinstance(t, (int, float)):
            with self._stats_lock:
                self.stopped[rec.key.rsplit("/", 1)[-1]] = float(t)

    def _wait_vehicles_stopped(self, timeout: float = 15.0) -> float | None:
        """The mission time of the last step every vehicle completed (None on timeout).

        Vehicles stop at the same step unless the stop record reached one just after it
        began the next step; the lockstep never completes a step some vehicle missed, so the
        earliest last step is the one the others finish."""
        want = {s.name for s in self.specs if s.is_vehicle}
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._stats_lock:
                if want <= set(self.stopped):
                    return min(self.stopped[v] for v in want)
            time.sleep(0.02)
        return None

    def expected_boards(self) -> set[str]:
        return {b for s in self.specs for b in s.boards}

    def run(self) -> dict[str, Any]:
        """Start the router, the monitor and (unless ``role`` is ROUTER) every node; wait for
        the end; stop in order; write and return ``summary.json``'s dict."""
        import zenoh

        from blackboard import Channel
        from blackboard.config import build_config, free_port
        from deploy import nodes
        from deploy.mission import mission_name, recording_metadata
        from deploy.monitor import MissionMonitor
        from deploy.recording import McapRecorder

        opts, mf = self.opts, self.mission_file
        wall0 = time.monotonic()
        self.out.mkdir(parents=True, exist_ok=True)
        logs = self.out / "logs"
        mission = opts.mission or mission_name(self.seed)
        spawn_nodes = opts.role is None
        world = nodes.make_world(self.scenario, self.seed, vehicles=set())
        monitor = self.monitor = MissionMonitor(
            self.scenario, [s.name for s in self.specs if s.is_vehicle]
        )
        recorder = None
        end = "not started"
        say = opts.progress
        with ExitStack() as stack:
            net = None
            if opts.hosts == "netns" and spawn_nodes:
                from deploy.netns import NetnsHosts

                net = stack.enter_context(
                    NetnsHosts(
                        hosts_of(self.specs),
                        link_delay_ms=opts.link_delay_ms,
                        link_rate_mbit=opts.link_rate_mbit,
                    )
                )
                router_ip = net.router_address
            else:
                router_ip = "127.0.0.1"
            listen = opts.listen or f"tcp/{router_ip}:{free_port(router_ip)}"
            conf, _ = build_config(ROUTER, (), [listen], ROUTER_CONFIG)
            router = zenoh.open(conf)
            stack.callback(router.close)
            connect = listen.replace("0.0.0.0", "127.0.0.1")
            mon_bb = open_board(mission, "monitor", connect=connect)
            stack.callback(mon_bb.close)
            meta = recording_metadata(mf.scenario, self.scenario, self.seed)
            meta["mission_file"] = str(mf.path)
            recorder = McapRecorder(self.out / "recording.mcap", metadata=meta)
            stack.callback(recorder.close)
            recorder.attach(mon_bb, "**")
            monitor.attach(mon_bb)
            mon_bb.watch(f"{STATS_PREFIX}/*", self._on_stats)
            mon_bb.watch(f"{STOPPED_PREFIX}/*", self._on_stopped)
            stack.callback(lambda: stop_children(self.children))
            if say:
                where = "network namespaces" if net else "local processes"
                say(f"mission {mission}: router {listen}, {len(self.specs)} nodes as {where}")
            if spawn_nodes:
                for spec in self.specs:
                    node_listen = None
                    if spec.host == GROUND:  # a ground peer listens on its host's address
                        ip = net.address(GROUND) if net else "127.0.0.1"
                        node_listen = f"tcp/{ip}:0"
                    cmd = self._command(spec, connect, mission, node_listen)
                    wrap = net.wrap(spec.host) if net else ()
                    log_path = logs / f"{spec.name}.log"
                    self.children.append(spawn(spec.name, cmd, log_path=log_path, wrap=wrap))
            try:
                if self._wait_join(mon_bb):
                    end = monitor.supervise(
                        observe_time=mf.observe_time,
                        max_sim_time=mf.max_time,
                        stop_at=lambda t: mon_bb.write(
                            STOP_KEY, {"stage": "at", "t": float(t)}, Channel.CONTROL
                        ),
                        say=say,
                        alive=lambda: self._alive() and self._present(mon_bb),
                    )
                else:
                    end = NODE_LOST
                if end != NODE_LOST:
                    # the vehicles stop stepping; the last step runs through DACLE and the centre
                    mon_bb.write(STOP_KEY, {"stage": "vehicles", "end": end}, Channel.CONTROL)
                    until = self._wait_vehicles_stopped()
                    if until is None or not monitor.settle(
                        [nodes.DACLE, nodes.CONTROL], until=until, timeout=15.0
                    ):
                        log.warning("the last step did not complete within 15 s")
                mon_bb.write(STOP_KEY, {"stage": "all", "end": end}, Channel.CONTROL)
                self._wait_stopped(timeout=20.0 if end != NODE_LOST else 5.0)
            except KeyboardInterrupt:
                end = "interrupted"
                try:
                    mon_bb.write(STOP_KEY, {"stage": "all", "end": end}, Channel.CONTROL)
                except Exception:  # noqa: BLE001 - the children get SIGTERM anyway
                    pass
                raise
            finally:
                stop_children(self.children)
                with self._stats_lock:
                    stats = dict(self.stats)
                stats["monitor"] = mon_bb.stats()
                self._finish(world, monitor, recorder, stats, wall0, end, opts.hosts)
        return self.summary

    def _finish(
        self,
        world: Any,
        monitor: Any,
        recorder: Any,
        stats: dict[str, Any],
        wall0: float,
        end: str,
        hosts: str,
    ) -> None:
        recorder.close()
        missing = self.expected_boards() - set(stats)
        if missing and end != "interrupted":
            log.warning("no final counters from %s", ", ".join(sorted(missing)))
        summary = monitor.summary(
            world.fire_positions(),
            self.seed,
            time.monotonic() - wall0,
            stats,
            recorder.bytes_by_channel,
        )
        summary["end"] = end
        summary["hosts"] = hosts if self.opts.role is None else "remote"
        monitor.write_outputs(
            self.out,
            summary,
            report=self.opts.report and end not in ("interrupted", "not started"),
        )
        self.summary = summary

    def _present(self, bb: Any) -> bool:
        """Every node's blackboard still in the mission (a remote node that died leaves)."""
        gone = self.expected_boards() - bb.nodes()
        if gone:
            log.error("node(s) %s left the mission", ", ".join(sorted(gone)))
        return not gone

    def _alive(self) -> bool:
        dead = [c for c in self.children if not c.alive()]
        for c in dead:
            log.error("node %s exited with %s (log: %s)", c.name, c.proc.returncode, c.log_path)
        return not dead

    def _wait_join(self, bb: Any) -> bool:
        """Wait until every node's blackboard is present (the lockstep waits anyway; this
        names the node that never came); False if a node process exited meanwhile."""
        want = self.expected_boards()
        deadline = time.monotonic() + self.opts.join_timeout
        while True:
            missing = want - bb.nodes()
            if not missing:
                return True
            if not self._alive():
                return False  # a node exited before the mission started
            if time.monotonic() > deadline:
                raise RuntimeError(
                    f"node(s) {', '.join(sorted(missing))} did not join within "
                    f"{self.opts.join_timeout:.0f} s"
                )
            time.sleep(0.1)

    def _wait_stopped(self, timeout: float = 20.0) -> None:
        """After ``all``: wait for every node's final counters and (local) every exit."""
        want = self.expected_boards()
        deadline = time.monotonic() + timeout
        all_exited: float | None = None
        while time.monotonic() < deadline:
            with self._stats_lock:
                have = set(self.stats)
            exited = not any(c.alive() for c in self.children)
            if want <= have and exited:
                return
            if exited and self.children:  # a node that died sends no counters: 1 s grace
                all_exited = all_exited or time.monotonic()
                if time.monotonic() - all_exited > 1.0:
                    return
            time.sleep(0.05)


def launch(options: LaunchOptions) -> dict[str, Any]:
    return Launcher(options).run()
