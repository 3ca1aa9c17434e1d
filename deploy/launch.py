"""``comets launch``: the mission with every node its own OS process.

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

The parts: :mod:`deploy.mission_file` reads the mission file, :mod:`deploy.plan` says which
node processes run on which host, :mod:`deploy.node_commands` builds their command lines,
:mod:`deploy.supervise` starts and stops the child processes, :mod:`deploy.launch_health` says
whether the running mission is still whole, and :mod:`deploy.node_process`
is what each of them runs (``comets node``). This module is the launcher that ties them up.
"""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import time
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from deploy.delivery import final_counters, wait_quiet
from deploy.faults import FaultActions, build_injector
from deploy.launch_health import MissionHealth
from deploy.mission_file import load_mission_file
from deploy.node_commands import ROUTER_CONFIG, node_command, router_command
from deploy.node_process import STOP_KEY, open_board
from deploy.plan import GROUND, ROUTER, NodeSpec, hosts_of, plan
from deploy.ratelimit import DEFAULT_FREQ, recorded_families, router_config_with_limits
from deploy.supervise import Child, Supervisor, spawn, stop_children, wait_listening

log = logging.getLogger(__name__)

#: ``MissionMonitor.supervise``'s answer when a node is gone (the run is then incomplete).
NODE_LOST = "a node stopped"
#: s of wall time between two refreshes of ``summary.partial.json``.
CHECKPOINT_EVERY_S = 5.0
#: s the vehicles' last step and DACLE's and the centre's completion of it are waited for.
LAST_STEP_TIMEOUT_S = 15.0
#: free-running end: wall s the boards cut off by a link still down are waited for, and the
#: quiet (no measure arriving) that then ends the wait for their records
REJOIN_AT_END_S = 15.0
#: (the quiet counts only while every emulated link is up, and lasts longer than Zenoh's
#: reconnect backoff after one: 0.5 + 1 + 2 s, measured in the router log)
QUIET_AT_END_S = 5.0
QUIET_TIMEOUT_S = 30.0
#: ... on these keys: measures still crossing a slow link, and what the ground still writes
#: for the vehicles and the centre (tasks, DACLE's alarms and events) in answer to them
CONSUMED_AT_END = ("aiip/*/*/measures", "uav/*/task", "dacle/**")


@dataclass
class LaunchOptions:
    """What ``comets launch`` takes."""

    mission_file: Path
    hosts: str = "local"  # local | netns
    role: str | None = None  # None: everything here; ROUTER, GROUND or a vehicle name
    seed: int | None = None
    out: Path | None = None
    speed: float | None = None
    realtime: bool = False  # free-running (docs/deploy.md): the world keeps the wall clock
    faults: str | None = None  # --faults PROFILE: links on every UAV and/or node faults
    mission: str | None = None  # blackboard mission name (default: unique per run)
    connect: str | None = None  # role ground/vehicle: the router
    listen: str | None = None  # the router's endpoint
    join_timeout: float = 180.0
    link_delay_ms: float | None = None  # netns: air-link one-way delay
    link_rate_mbit: float | None = None  # netns: air-link rate
    report: bool = True
    progress: Callable[[str], None] | None = print
    secure: bool = False  # the secure profile (deploy/secure.py): TLS, mTLS, passwords, ACL
    certs: Path | None = None  # its certificate folder (default: a fresh CA in OUT/certs)
    rate_limit: float = DEFAULT_FREQ  # puts/s per source on each consumed key (0: none)
    stall_timeout: float = 120.0  # s of wall time without lockstep progress: the mission ends
    live_port: int | None = None  # serve the Foxglove live view on 127.0.0.1:live_port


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
        if options.certs is not None and not options.secure:
            raise ValueError("--certs goes with --secure")
        self.certs = None
        if options.secure:
            self.certs = Path(options.certs) if options.certs else self.out / "certs"
        roles = [ROUTER, *hosts_of(self.specs)]
        if options.role is not None and options.role not in roles:
            raise ValueError(f"--role must be one of {', '.join(roles)}, got {options.role!r}")
        self.sup = Supervisor()
        self.injector = build_injector(
            mf,
            self.specs,
            options.faults,
            realtime=options.realtime,
            remote=options.role is not None,
            speed=self.speed or 1.0,
            seed=self.seed,
        )
        self.actions = FaultActions(self.sup, self.specs)
        self._last_checkpoint = -1e9
        self._ckpt_args: tuple | None = None
        self._role_children: list[Child] = []
        self._local_routers: dict[str, str] = {}  # vehicle host -> its on-board router
        self.monitor: Any = None
        self.health: MissionHealth | None = None  # while run() runs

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
        if self.opts.secure and self.opts.certs is None:
            raise ValueError(f"--role {role} --secure needs --certs DIR (from `comets certs`)")
        if self.certs is not None:
            from deploy import secure

            missing = secure.has_certificates(
                self.certs, [s.name for s in self.specs if s.host == role]
            )
            if missing:
                raise ValueError(f"certificate folder {self.certs} lacks {', '.join(missing)}")
        if any(s.name == "dacle" and s.host == role for s in self.specs):
            self._refuse_mixed_runs()
        for name, cmd in self.role_commands(role, self.opts.connect, self.opts.mission):
            self._role_children.append(spawn(name, cmd, log_path=None))
        try:
            codes = [c.proc.wait() for c in self._role_children]
        except KeyboardInterrupt:
            stop_children(self._role_children)
            raise
        return 0 if all(c == 0 for c in codes) else 1

    def role_commands(self, role: str, connect: str, mission: str) -> list[tuple[str, list[str]]]:
        """``(node, command)`` of every node ``--role ROLE`` starts on its host."""
        return [
            (s.name, self._command(s, connect, mission, None)) for s in self.specs if s.host == role
        ]

    @property
    def children(self) -> list[Child]:
        return self._children()

    def _children(self) -> list[Child]:
        return self.sup.children + self._role_children

    def _local_router(self, host: str) -> str:
        """The endpoint of ``host``'s on-board router (a free loopback port, kept for the run)."""
        if host not in self._local_routers:
            from blackboard.config import free_port

            self._local_routers[host] = f"tcp/127.0.0.1:{free_port()}"
        return self._local_routers[host]

    def _command(self, spec: NodeSpec, connect: str, mission: str, listen: str | None) -> list[str]:
        config, local = None, None
        if self.certs is not None:  # every node a TLS client of the router, with its identity
            from deploy.secure import config_path

            config, listen = config_path(self.certs, spec.name), None
        elif spec.host != GROUND and self.opts.realtime:
            # free-running, a vehicle's nodes reach the mission through its on-board router
            # (lockstep launches keep every node a direct client: their outcome is checked
            # against the embedded run's, tests/deploy/test_launch_e2e.py)
            local = self._local_router(spec.host)
            if not spec.is_vehicle:
                connect = local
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
            realtime=self.opts.realtime,
            config=config,
            local_router=local,
            on_board=self._on_board_cameras(spec),
            observe_time=self.mission_file.observe_time,
        )

    @property
    def router_rate_limit(self) -> float:
        """Puts/s per source and consumed key at the router (0: none). Lockstep launches only:
        free-running, a link's queue reaches the router in bursts (a modem's backlog, the
        end of an outage), and Zenoh's downsampling, a frequency filter, dropped all but the
        first record of each burst: 7 of 2185 CONTROL records DACLE consumes were lost that
        way over radio-modem-64k (deploy/ratelimit.py)."""
        return 0.0 if self.opts.realtime else float(self.opts.rate_limit or 0.0)

    def _on_board_cameras(self, spec: NodeSpec) -> list[str]:
        """A vehicle's cameras whose AIIP the mission file puts on board."""
        if not spec.is_vehicle:
            return []
        uav = spec.name[len("sim-") :]
        return sorted(c for (u, c), yes in self.mission_file.on_board.items() if yes and u == uav)

    # -- the whole mission -----------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        """Start the router, the monitor and (unless ``role`` is ROUTER) every node; wait for
        the end; stop in order; write and return ``summary.json``'s dict."""

        from blackboard import Channel
        from blackboard.config import free_port
        from deploy import nodes
        from deploy.mission import mission_name, recording_metadata
        from deploy.monitor import MissionMonitor
        from deploy.recording import McapRecorder

        opts, mf = self.opts, self.mission_file
        wall0 = time.monotonic()
        if opts.role is None:
            self._refuse_mixed_runs()
        self.out.mkdir(parents=True, exist_ok=True)
        logs = self.out / "logs"
        mission = opts.mission or mission_name(self.seed)
        spawn_nodes = opts.role is None
        world = nodes.make_world(self.scenario, self.seed, vehicles=set())
        monitor = self.monitor = MissionMonitor(
            self.scenario,
            [s.name for s in self.specs if s.is_vehicle],
            video_dir=self.out if opts.report else None,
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
            proto = "tls" if self.certs is not None else "tcp"
            listen = opts.listen or f"{proto}/{router_ip}:{free_port(router_ip)}"
            router_config, monitor_config, router_eps = ROUTER_CONFIG, None, [listen]
            if self.certs is not None:
                from deploy import secure

                router_config, monitor_config, router_eps = secure.launch_configs(
                    self.certs, self.specs, listen, router_ip, make=opts.certs is None
                )
            if spawn_nodes:  # leaves a summary.json even if this process is killed
                self._watchdog = subprocess.Popen(
                    [sys.executable, "-m", "deploy.watchdog", str(os.getpid()), str(self.out)],
                    stdin=subprocess.DEVNULL,
                    start_new_session=True,
                )
            # the router is its own process (supervised: restarted on the same endpoint if it
            # dies), so neither a router crash nor this process's monitor takes the other down
            if self.router_rate_limit:
                router_config = router_config_with_limits(
                    router_config, self.out / "router.json5", self.specs, self.router_rate_limit
                )
            router_cmd = router_command(router_config, router_eps)
            self.sup.add(ROUTER, router_cmd, log_path=logs / "router.log")
            stack.callback(lambda: self.sup.stop(names=[ROUTER]))
            if not wait_listening(listen, timeout=30.0, alive=self.sup.check):
                raise RuntimeError(f"the router did not listen on {listen} (see {logs}/router.log)")
            connect = listen.replace("0.0.0.0", "127.0.0.1")
            inj = self.injector
            if inj is not None:  # one link proxy per UAV (TLS crosses it untouched)
                from deploy.linkproxy import parse_endpoint

                inj.open_links(parse_endpoint(connect), listen_host=router_ip, proto=proto)
                stack.callback(inj.close)
            mon_bb = open_board(mission, "monitor", connect=connect, config=monitor_config)
            stack.callback(mon_bb.close)
            meta = recording_metadata(mf.scenario, self.scenario, self.seed)
            meta["mission_file"] = str(mf.path)
            path = self.out / "recording.mcap"
            path.unlink(missing_ok=True)  # a new run: the old recording goes
            recorder = McapRecorder(
                path, metadata=meta, area=self.scenario.area, live_port=opts.live_port
            )
            stack.callback(recorder.close)
            if say and recorder.live_port is not None:
                say(f"live view: Foxglove WebSocket ws://127.0.0.1:{recorder.live_port}")
            # not "**": junk keys must not reach the monitor; free-running, not the frames of
            # an on-board AIIP either (they would cross the vehicle's link for the recording)
            cameras = [(u, c.name) for u, v in world.vehicles.items() for c in v.model.cameras]
            aboard = [k for k, on in mf.on_board.items() if on] if opts.realtime else []
            for family in recorded_families(cameras, aboard):
                recorder.attach(mon_bb, family)
            monitor.attach(mon_bb)
            self._ckpt_args = (world, monitor, recorder, wall0)
            health = self.health = MissionHealth(
                mon_bb, self.specs, self.sup, self.actions, opts.stall_timeout, self._children
            )
            stack.callback(lambda: self.sup.stop(names=self._node_names()))
            if say:
                where = "network namespaces" if net else "local processes"
                if self.certs is not None:
                    where += f", secure profile (certificates in {self.certs})"
                say(f"mission {mission}: router {listen}, {len(self.specs)} nodes as {where}")
            if spawn_nodes:
                for spec in self.specs:
                    node_listen = None
                    # a ground peer listens on its host's address (secure: every node a client)
                    if spec.host == GROUND and self.certs is None:
                        ip = net.address(GROUND) if net else "127.0.0.1"
                        node_listen = f"tcp/{ip}:0"
                    via = inj.endpoint(spec.host) if inj is not None else None
                    cmd = self._command(spec, via or connect, mission, node_listen)
                    wrap = net.wrap(spec.host) if net else ()
                    log_path = logs / f"{spec.name}.log"
                    self.sup.add(spec.name, cmd, log_path=log_path, wrap=wrap)
            try:
                if health.wait_join(opts.join_timeout):
                    if inj is not None:
                        self.actions.start(inj, monitor.sim_time)
                    end = monitor.supervise(
                        observe_time=mf.observe_time,
                        max_sim_time=mf.max_time,
                        stop_at=lambda t: mon_bb.write(
                            STOP_KEY, {"stage": "at", "t": float(t)}, Channel.CONTROL
                        ),
                        say=say,
                        alive=self._still_running,
                    )
                else:
                    end = NODE_LOST
                if end == NODE_LOST and health.stalled:
                    end = health.stalled
                if end != NODE_LOST:
                    # the vehicles stop stepping; the last step runs through DACLE and the centre
                    mon_bb.write(STOP_KEY, {"stage": "vehicles", "end": end}, Channel.CONTROL)
                    until = health.wait_vehicles_stopped(timeout=LAST_STEP_TIMEOUT_S)
                    if until is None or not monitor.settle(
                        nodes.settling_nodes(not opts.realtime),
                        until=until,
                        timeout=LAST_STEP_TIMEOUT_S,
                    ):
                        log.warning("the last step did not complete within 15 s")
                    if opts.realtime:  # measures of frames still on a slow link reach DACLE
                        missing = health.wait_rejoined(timeout=REJOIN_AT_END_S)
                        if missing:
                            log.warning("not back at the end: %s", ", ".join(sorted(missing)))
                        links_down = None if inj is None else inj.any_link_down
                        wait_quiet(
                            mon_bb,
                            CONSUMED_AT_END,
                            quiet=QUIET_AT_END_S,
                            timeout=QUIET_TIMEOUT_S,
                            busy=links_down,
                        )
                mon_bb.write(STOP_KEY, {"stage": "all", "end": end}, Channel.CONTROL)
                health.wait_stopped(timeout=20.0 if end != NODE_LOST else 5.0)
            except KeyboardInterrupt:
                end = "interrupted"
                try:
                    mon_bb.write(STOP_KEY, {"stage": "all", "end": end}, Channel.CONTROL)
                except Exception as exc:  # noqa: BLE001 - the children get SIGTERM anyway
                    log.warning("could not write %s on interrupt: %s", STOP_KEY, exc)
                raise
            finally:
                self.sup.stop(names=self._node_names())
                stats = health.stats()
                stats["monitor"] = final_counters(mon_bb)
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
        try:
            recorder.close()
        except Exception:  # noqa: BLE001 - the summary must be written even so
            log.exception("the recorder failed at close; recording.mcap may be incomplete")
        assert self.health is not None  # made before any node starts
        missing = self.health.expected_boards() - set(stats)
        if missing and end != "interrupted":
            log.warning("no final counters from %s", ", ".join(sorted(missing)))
        summary = self._summary(world, monitor, recorder, stats, wall0, end)
        core = stats.get("dacle", {}).get("node")
        if isinstance(core, dict):  # DACLE's own counters: what it accepted, dropped as duplicate
            summary["supervision"]["dacle_counts"] = core.get("counts", {})
        summary["hosts"] = hosts if self.opts.role is None else "remote"
        monitor.write_outputs(
            self.out,
            summary,
            report=self.opts.report and end not in ("interrupted", "not started"),
            dem=world.dem,
        )
        self.summary = summary

    def _refuse_mixed_runs(self) -> None:
        """A launch always starts the vehicles at t = 0: DACLE state left in ``OUT`` by an
        earlier run would be fused with the new one (791 readings instead of 492, once).
        Within a run, a restarted DACLE resumes from it (:data:`deploy.supervise.POLICIES`)."""
        state = self.out / "dacle_state"
        if state.is_dir() and any(state.iterdir()):
            raise ValueError(
                f"{state} holds DACLE state of an earlier run: a new launch starts the vehicles "
                "at t = 0 and would fuse both runs; give another --out (or remove that folder)"
            )

    def _node_names(self) -> list[str]:
        return [s.name for s in self.specs]

    def _summary(self, world, monitor, recorder, stats, wall0, end) -> dict[str, Any]:
        summary = monitor.summary(
            world.fire_positions(),
            self.seed,
            time.monotonic() - wall0,
            stats,
            recorder.bytes_by_channel,
        )
        summary["end"] = end
        summary["supervision"] = self.sup.summary()
        if self.injector is not None:  # the links and the faults applied, with their times
            from deploy.link_usage import link_usage, on_board_keys

            summary |= self.injector.summary()
            routed = self.opts.realtime and self.certs is None  # on-board routers
            local = on_board_keys(self.mission_file.on_board) if routed else set()
            summary["link_usage"] = link_usage(stats, self.specs, summary["links"], local)
        return summary

    def _still_running(self) -> bool:
        """:meth:`MissionHealth.ok`, refreshing the checkpoint on the way."""
        self._checkpoint()
        assert self.health is not None
        return self.health.ok()

    def _checkpoint(self, every: float = CHECKPOINT_EVERY_S) -> None:
        """Refresh ``summary.partial.json`` (what the watchdog reports if this process dies)."""
        now = time.monotonic()
        if now - self._last_checkpoint < every or self._ckpt_args is None:
            return
        self._last_checkpoint = now
        try:
            stats = self.health.stats() if self.health is not None else {}
            summary = self._summary(*self._ckpt_args[:3], stats, self._ckpt_args[3], "running")
            tmp = self.out / "summary.partial.json.tmp"
            tmp.write_text(json.dumps(summary, indent=2) + "\n")
            os.replace(tmp, self.out / "summary.partial.json")
        except Exception as exc:  # noqa: BLE001 - a checkpoint must never end the mission
            log.debug("checkpoint failed: %s", exc)


def launch(options: LaunchOptions) -> dict[str, Any]:
    return Launcher(options).run()
