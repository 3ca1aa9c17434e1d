"""``comets mission``: the paper's §5 experiment end to end on an embedded blackboard.

Every subsystem is a node of an in-process :class:`blackboard.Mesh` and talks to the others only
through the blackboard:

    vehicles (uav_sim)  ──poses, fire-sensor readings, JPEG frames──▶  AIIP per camera
    AIIP ──measures, views──▶ DACLE ──alarms, events, grid──▶ control centre ──tasks──▶ vehicles

The run is in lockstep (:mod:`comets_core.lockstep`, wiring in :mod:`deploy.nodes`): each
simulated step is complete only when every consumer has processed it, so the outcome depends on
the seed alone, and the simulation goes as fast as the consumers keep up (or at ``speed`` × real
time). A passive monitor node (:mod:`deploy.monitor`) records every record to
``recording.mcap`` and collects what the summary and the report need.

``realtime=True`` runs it free instead (docs/deploy.md, "Free-running mode"): the world keeps
``speed`` × real time whether or not the consumers keep up, and the outcome may then depend on
timing (that is the point: links and nodes that fall behind change what the fleet sees).
"""

from __future__ import annotations

import logging
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from blackboard import Blackboard, Mesh
from deploy import nodes
from deploy.delivery import final_counters, wait_quiet
from deploy.mission_summary import format_table
from deploy.monitor import MissionMonitor
from deploy.recording import McapRecorder
from uav_sim.scenario import Scenario, load_scenario

log = logging.getLogger(__name__)

__all__ = ["MissionOptions", "Mission", "format_table", "run_mission", "recording_metadata"]


@dataclass
class MissionOptions:
    """What ``comets mission`` takes (times in simulated seconds)."""

    scenario: str | Scenario = "lousa"  # built-in name, TOML file, or a Scenario
    seed: int | None = None
    out: Path | None = None
    speed: float | None = None  # None: as fast as the consumers keep up (realtime: 1.0)
    realtime: bool = False  # free-running: the world keeps the wall clock, nobody waits
    step: float = 1.0
    max_sim_time: float = 1800.0
    observe_time: float = 60.0
    patrol_budget: float | None = None  # s; None: the scenario's ([search] patrol_budget)
    revisit_period: float | None = None  # s; None: the scenario's
    record: bool = True
    report: bool = True
    progress: Callable[[str], None] | None = print
    listen: str | None = None  # the embedded router's endpoint (None: a free loopback port)
    mission: str | None = None  # mission key chunk (None: a fresh unique one)
    live_port: int | None = None  # serve the Foxglove live view on 127.0.0.1:live_port


def default_out_dir(scenario: str, seed: int) -> Path:
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    return Path("runs") / f"{Path(scenario).stem}-{seed}-{stamp}"


def recording_metadata(scenario_arg: str, scenario: Scenario, seed: int) -> dict[str, str]:
    """What ``comets replay`` needs to rebuild DACLE's inputs (scenario file or name, seed)."""
    path = Path(scenario_arg)
    return {
        "scenario": scenario.name,
        "scenario_path": str(path.resolve()) if path.is_file() else scenario_arg,
        "seed": str(seed),
    }


def mission_name(seed: int) -> str:
    """A mission key chunk unique to this run (two runs on one host never mix)."""
    return f"m{seed}x{time.time_ns() % 10**12}"


class Mission:
    """One run of the mission (module docstring); :meth:`run` returns ``summary.json``'s dict."""

    def __init__(self, options: MissionOptions) -> None:
        self.opts = options
        given = options.scenario
        self.scenario: Scenario = given if isinstance(given, Scenario) else load_scenario(given)
        patrol = {
            k: float(v)
            for k, v in (
                ("patrol_budget", options.patrol_budget),
                ("revisit_period", options.revisit_period),
            )
            if v is not None
        }
        if patrol:
            self.scenario = replace(self.scenario, **patrol)
        # each confirmed fire is orbited observe_time s (uav_sim.observation)
        self.scenario = replace(self.scenario, observe_dwell=float(options.observe_time))
        self.label = given if isinstance(given, str) else self.scenario.name
        self.seed = self.scenario.seed if options.seed is None else int(options.seed)
        self.out = Path(options.out) if options.out else default_out_dir(self.label, self.seed)
        self.monitor: MissionMonitor | None = None
        self.name = options.mission or mission_name(self.seed)

    def run(self) -> dict[str, Any]:
        """Run to the end (or Ctrl-C: ``end`` = ``"interrupted"``, outputs written, and the
        ``KeyboardInterrupt`` raised again) and return the summary."""
        if self.out.exists() and not self.out.is_dir():
            raise NotADirectoryError(f"--out {self.out} exists and is not a folder")
        self.out.mkdir(parents=True, exist_ok=True)
        # a new mission: DACLE must not resume a previous run's state from the same folder
        shutil.rmtree(self.out / "dacle_state", ignore_errors=True)
        wall0 = time.monotonic()
        lockstep = not self.opts.realtime
        world = nodes.make_world(self.scenario, self.seed, lockstep=lockstep)
        topo = nodes.Topology.embedded(world)
        monitor = self.monitor = MissionMonitor(
            self.scenario, topo.sims, video_dir=self.out if self.opts.report else None
        )
        mesh = Mesh(self.name, listen=self.opts.listen)
        say = self.opts.progress
        if say is not None:
            say(
                f"mission {self.name}: router {mesh.endpoint} (comets bb watch 'uav/*/pose' "
                f"--connect {mesh.endpoint} --mission {self.name})"
            )
        stoppers: list[Callable[[], None]] = []
        recorder = None
        end = "not started"
        interrupted = False
        counted: dict[str, Any] = {}  # node name → the node whose own counters it reports

        def board(name: str) -> Blackboard:
            # lockstep: no sample dropped on a busy machine, or the seeded run would differ
            return mesh.node(name, lossless=lockstep)

        try:
            mon_bb = mesh.node("monitor")
            if self.opts.record or self.opts.live_port is not None:
                meta = recording_metadata(self.label, self.scenario, self.seed)
                meta["mission"] = self.name
                path = self.out / "recording.mcap" if self.opts.record else None
                if path is not None:
                    path.unlink(missing_ok=True)  # a new run: the old recording goes
                recorder = McapRecorder(
                    path, metadata=meta, area=self.scenario.area, live_port=self.opts.live_port
                )
                if say is not None and recorder.live_port is not None:
                    say(f"live view: Foxglove WebSocket ws://127.0.0.1:{recorder.live_port}")
                recorder.attach(mon_bb, "**")
            monitor.attach(mon_bb)
            dacle = nodes.build_dacle(
                board(nodes.DACLE), world, topo, self.out / "dacle_state", lockstep=lockstep
            ).start()
            stoppers.append(dacle.stop)
            counted[nodes.DACLE] = dacle
            for uav, cam in topo.cameras:
                bb = board(nodes.aiip_name(uav, cam))
                aiip = nodes.build_aiip(bb, world, topo, uav, cam, lockstep=lockstep)
                stoppers.append(aiip.start().stop)
                counted[nodes.aiip_name(uav, cam)] = aiip
            control = nodes.build_control(
                board(nodes.CONTROL), world, topo, lockstep=lockstep
            ).start()
            stoppers.append(control.stop)
            counted[nodes.CONTROL] = control
            boards = {name: board(name) for name in world.vehicles}
            sim = nodes.build_simulation(
                world,
                boards,
                board("sim"),
                "sim",
                speed=self.opts.speed,
                step=self.opts.step,
                lockstep=lockstep,
            ).start()
            stoppers.insert(0, sim.stop)
            counted["sim"] = sim
            end = "running"
            end = monitor.supervise(
                observe_time=self.opts.observe_time,
                max_sim_time=self.opts.max_sim_time,
                stop_at=lambda t: setattr(sim, "stop_at", t),
                say=say,
            )
            sim.halt()  # no new step; let the last one run through DACLE and the control centre
            if not monitor.settle(nodes.settling_nodes(lockstep), until=world.t):
                log.warning("the last step did not complete within 10 s")
            if self.opts.realtime:  # measures of frames still in flight reach DACLE
                wait_quiet(mon_bb, "aiip/*/*/measures")
        except KeyboardInterrupt:
            end, interrupted = "interrupted", True
        finally:
            for stop in stoppers:
                try:
                    stop()
                except Exception:  # noqa: BLE001 - shutting down must reach every node
                    log.exception("stopping a node failed")
            if recorder is not None:
                recorder.close()
            stats = {name: final_counters(bb, counted.get(name)) for name, bb in mesh.nodes.items()}
            mesh.close()
        summary = monitor.summary(
            world.fire_positions(),
            self.seed,
            time.monotonic() - wall0,
            stats,
            None if recorder is None else recorder.bytes_by_channel,
        )
        summary["end"] = end
        if recorder is not None:
            summary["recording"] = {
                "records": recorder.count,
                "refused": recorder.refused,
                "unviewed": recorder.unviewed,
            }
        monitor.write_outputs(
            self.out, summary, report=self.opts.report and not interrupted, dem=world.dem
        )
        if interrupted:
            raise KeyboardInterrupt
        return summary


def run_mission(options: MissionOptions) -> dict[str, Any]:
    return Mission(options).run()
