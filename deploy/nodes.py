"""How a mission's nodes are built and wired in lockstep: shared by the embedded mission
(``comets mission``, every node in one process) and the launcher (``comets launch``, every node
its own process). The same factories, the same node names, the same keys: only the process
boundaries move.

Lockstep topology (:mod:`comets_core.lockstep`)::

    sim node(s) ──▶ AIIP per camera ──▶ DACLE ──▶ control centre ──▶ sim node(s)
         └──────────────────────────────▶ DACLE, control centre (readings, poses)

Embedded, one simulator node ``sim`` steps every vehicle; launched, each vehicle is its own
simulator node ``sim-<uav>``. Each consumer waits for all of its upstream nodes.

With ``lockstep=False`` (free-running, ``--realtime``) nobody waits: the simulator keeps the
wall clock (``speed`` × real time) and only reports its steps, each AIIP takes the freshest
frame (one waiting at most: frames nobody read are replaced), DACLE fuses as records come
through its reorder window and reports how far it fused, the control centre acts on each event
as it arrives. Control records still queue and are never dropped (their QoS, blackboard/qos.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from aiip.detector import FireDetector
from aiip.node import AiipNode
from aiip.pipeline import FrameProcessor
from blackboard import Board
from comets_core import keys
from comets_core.lockstep import ProgressReporter, StepBarrier
from dacle.core import DacleConfig
from dacle.node import DacleNode
from uav_sim.control_centre import ControlCentre
from uav_sim.image_channel import ChannelConfig, ImageChannel
from uav_sim.node import ControlCentreNode, SimulationNode
from uav_sim.scenario import Scenario
from uav_sim.world import World

#: The cameras whose AIIP looks for fire (Karma's stereo bench only takes overview images).
FIRE_CAMERAS = (("heliv", "ir"), ("heliv", "visual"), ("marvin", "photo"))
#: Cameras send images while confirming and observing (paper §5: the UV sweep finds alarms,
#: Heliv's cameras confirm them, both helicopters and the airship observe the fire).
STREAM_TASKS = frozenset({"hold", "goto_view", "observe", "overview"})
DACLE = "dacle"
CONTROL = "control"


def aiip_name(uav: str, cam: str) -> str:
    return f"aiip-{uav}-{cam}"


@dataclass(frozen=True)
class Topology:
    """Which lockstep nodes exist: the simulator node of each vehicle and the fire cameras."""

    sim_of: dict[str, str]  # vehicle → its simulator node name
    cameras: tuple[tuple[str, str], ...]

    @classmethod
    def embedded(cls, world: World) -> Topology:
        return cls({uav: "sim" for uav in world.vehicles}, _cameras(world))

    @classmethod
    def per_vehicle(cls, world: World) -> Topology:
        return cls({uav: f"sim-{uav}" for uav in world.vehicles}, _cameras(world))

    @property
    def sims(self) -> list[str]:
        return sorted(set(self.sim_of.values()))

    @property
    def aiips(self) -> list[str]:
        return [aiip_name(u, c) for u, c in self.cameras]


def _cameras(world: World) -> tuple[tuple[str, str], ...]:
    return tuple((u, c) for u, c in FIRE_CAMERAS if u in world.vehicles)


def settling_nodes(lockstep: bool) -> list[str]:
    """Nodes whose progress must reach the last step before a mission's outputs are final
    (free-running, the control centre reports no progress: it acts on each event at once)."""
    return [DACLE, CONTROL] if lockstep else [DACLE]


def dacle_config(scenario: Scenario) -> DacleConfig:
    """DACLE's configuration for a scenario: the grid covers the search area at 1 m²."""
    area = scenario.area
    shape = (int(round(area.size[1])), int(round(area.size[0])))
    return DacleConfig(grid_origin=(area.e_min, area.n_min), grid_shape=shape)


#: Free-running: s between two poses a vehicle publishes (lockstep: the world's 0.2 s). A pose
#: crosses the air link; 2 Hz is 3 m apart at the fastest vehicle's 6 m/s, well inside the
#: control centre's 8 m (search path) and 3 m (viewpoint, where the vehicle hovers) tests, and
#: frames carry their own pose of the frame's time.
FREE_POSE_PERIOD = 0.5


def make_world(
    scenario: Scenario, seed: int, vehicles: set[str] | None = None, *, lockstep: bool = True
) -> World:
    """The simulated world (only ``vehicles`` active when given: one vehicle per process;
    free-running, poses every :data:`FREE_POSE_PERIOD`)."""
    extra = {} if lockstep else {"pose_period": FREE_POSE_PERIOD}
    world = World(scenario, seed=seed, idle_cameras=False, stream_tasks=STREAM_TASKS, **extra)
    if vehicles is not None:
        for name in world.vehicles:
            world.set_active(name, name in vehicles)
    return world


#: Free-running: frames a slow AIIP keeps waiting (the freshest; older ones are replaced).
FREE_FRAME_QUEUE = 1


def build_dacle(
    bb: Board, world: World, topo: Topology, state_dir: Path | None, *, lockstep: bool = True
) -> DacleNode:
    if not lockstep:
        return DacleNode(
            bb,
            dacle_config(world.scenario),
            dem=world.dem,
            state_dir=state_dir,
            progress=ProgressReporter(bb, DACLE),
        )
    barrier = StepBarrier(
        bb,
        DACLE,
        [*topo.sims, *topo.aiips],
        consumes=lambda k: k.endswith("/firesensor") or k.startswith("aiip/"),
    )
    return DacleNode(
        bb,
        dacle_config(world.scenario),
        dem=world.dem,
        state_dir=state_dir,
        barrier=barrier,
    )


def build_aiip(
    bb: Board, world: World, topo: Topology, uav: str, cam: str, *, lockstep: bool = True
) -> AiipNode:
    kind = world.vehicles[uav].model.camera(cam).info.kind
    detector = FireDetector.load("ir" if kind == "ir" else "visual")
    processor = FrameProcessor(detector, world.dem)
    if not lockstep:
        return AiipNode(bb, uav, cam, processor, frame_queue=FREE_FRAME_QUEUE, ack_frames=True)
    frame_key = keys.uav_frame(uav, cam)
    barrier = StepBarrier(
        bb, aiip_name(uav, cam), [topo.sim_of[uav]], consumes=lambda k: k == frame_key
    )
    return AiipNode(bb, uav, cam, processor, barrier=barrier)


def build_control(
    bb: Board, world: World, topo: Topology, *, lockstep: bool = True
) -> ControlCentreNode:
    centre = ControlCentre.for_scenario(world.scenario, world.ground_height)
    if not lockstep:
        return ControlCentreNode(bb, centre, start_after=0.0)
    barrier = StepBarrier(
        bb,
        CONTROL,
        [DACLE, *topo.sims],
        consumes=lambda k: (
            k == keys.DACLE_EVENTS or k.endswith("/pose") or k.startswith(keys.dacle_alarm(""))
        ),
    )
    return ControlCentreNode(bb, centre, barrier=barrier)


def image_channels(
    world: World,
    uavs: set[str] | list[str],
    on_board: set[tuple[str, str]] | frozenset[tuple[str, str]] = frozenset(),
) -> dict[tuple[str, str], ImageChannel]:
    """An adaptive image channel (paper §2.2) for each fire camera of ``uavs`` whose AIIP is
    on the ground: from the camera's own JPEG quality and period down to the floor of its
    detector's characterization (:meth:`aiip.detector.FireDetector.quality_floor`). The
    ``on_board`` cameras get none: their frames stay on the vehicle, and a channel would only
    measure the AIIP's processing time as if it were the link's delay."""
    out: dict[tuple[str, str], ImageChannel] = {}
    floors: dict[str, int] = {}
    for uav, cam in _cameras(world):
        if uav not in uavs or (uav, cam) in on_board:
            continue
        setup = world.vehicles[uav].model.camera(cam)
        sensor = "ir" if setup.info.kind == "ir" else "visual"
        if sensor not in floors:
            floors[sensor] = FireDetector.load(sensor).quality_floor()
        floor = min(floors[sensor], setup.quality)
        out[(uav, cam)] = ImageChannel(
            ChannelConfig(quality=setup.quality, floor=floor), setup.period
        )
    return out


def build_simulation(
    world: World,
    boards: dict[str, Board],
    sim_bb: Board,
    name: str,
    *,
    speed: float | None,
    step: float,
    write_clock: bool = True,
    lockstep: bool = True,
    on_board: set[tuple[str, str]] | frozenset[tuple[str, str]] = frozenset(),
) -> SimulationNode:
    """The simulator node ``name`` publishing the vehicles in ``boards`` (each on its own
    blackboard node, the writer of that vehicle's slots). Free-running (``lockstep=False``)
    it keeps ``speed`` × real time (1 when None), only reports its steps, and sends each fire
    camera's frames whose AIIP is not ``on_board`` through an adaptive image channel
    (:func:`image_channels`)."""
    if not lockstep:
        return SimulationNode(
            world,
            boards,
            sim_bb,
            speed=speed or 1.0,
            step=step,
            barrier=ProgressReporter(sim_bb, name),
            write_clock=write_clock,
            channels=image_channels(world, set(boards), on_board),
        )
    # only the tasks of its own vehicles: a per-vehicle simulator never sees the others'
    tasks = {keys.uav_task(uav) for uav in boards}
    barrier = StepBarrier(sim_bb, name, [CONTROL], consumes=tasks.__contains__)
    return SimulationNode(
        world, boards, sim_bb, speed=speed, step=step, barrier=barrier, write_clock=write_clock
    )
