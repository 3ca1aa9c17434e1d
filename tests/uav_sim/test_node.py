"""Vehicle and control-centre nodes on a real (in-process, loopback) blackboard mesh."""

from __future__ import annotations

import time

import numpy as np
import pytest

from comets_core import keys
from comets_core.messages import Event, Frame, Pose

blackboard = pytest.importorskip("blackboard")


def _wait(pred, timeout=10.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.02)
    return False


@pytest.fixture
def mission(small_scenario, small_terrain):
    from uav_sim.control_centre import ControlCentre
    from uav_sim.control_config import ControlCentreConfig
    from uav_sim.node import ControlCentreNode, SimulationNode
    from uav_sim.world import World

    world = World(small_scenario, terrain=small_terrain, cameras={"heliv/ir"})
    with blackboard.Mesh("simtest") as mesh:
        boards = {name: mesh.node(name) for name in world.vehicles}
        sim = SimulationNode(world, boards, mesh.node("sim"), speed=20.0, step=0.2)
        s = small_scenario
        centre = ControlCentre(
            s.area,
            world.ground_height,
            {v.name: v.type for v in s.vehicles},
            ControlCentreConfig(search_spacing=30.0),
        )
        control = ControlCentreNode(mesh.node("control"), centre, start_after=2.0)
        observer = mesh.node("observer")
        sim.start()
        control.start()
        try:
            yield world, sim, control, centre, observer, mesh
        finally:
            control.stop()
            sim.stop()


def test_poses_frames_clock_and_tasks_flow(mission):
    world, sim, control, centre, observer, mesh = mission
    poses = observer.replicate("uav/*/pose")
    frames = observer.replicate("uav/heliv/cam/ir/frame")
    assert _wait(lambda: observer.read(keys.uav_pose("marvin")) is not None)
    assert _wait(lambda: observer.read(keys.uav_frame("heliv", "ir")) is not None)
    pose = Pose.from_dict(observer.read(keys.uav_pose("marvin")).value)
    # the vehicle's pose record leaves the ground truth out and packs C_s (8 numbers)
    assert pose.true_position is None and pose.cov.shape == (8, 8)
    assert np.asarray(observer.read(keys.uav_pose("marvin")).value["cov"]).shape == (8,)
    frame = Frame.from_dict(observer.read(keys.uav_frame("heliv", "ir")).value)
    assert frame.camera.kind == "ir" and frame.jpeg[:2] == b"\xff\xd8"
    assert _wait(lambda: (observer.read(keys.CLOCK) or None) is not None)
    t1 = observer.read(keys.CLOCK).value["t"]
    assert _wait(lambda: observer.read(keys.CLOCK).value["t"] > t1 + 1.0)
    # The control centre started the search; the vehicle obeys it.
    assert _wait(lambda: world.vehicles["marvin"].task.kind == "search")
    assert sim.published["firesensor"] > 0 or _wait(lambda: sim.published["firesensor"] > 0)
    poses.close()
    frames.close()


def test_event_replans_and_vehicle_leaving_is_replanned(mission):
    world, sim, control, centre, observer, mesh = mission
    assert _wait(lambda: world.vehicles["marvin"].task.kind == "search")
    dacle = mesh.node("dacle")
    ev = Event(t=5.0, type="detected", alarm=1, position=np.array([5.0, -3.0, 150.0]), p=0.8)
    dacle.write(keys.DACLE_EVENTS, ev.to_dict(), blackboard.Channel.CONTROL)
    assert _wait(lambda: world.vehicles["heliv"].task.kind == "goto_view")
    assert world.vehicles["marvin"].task.kind == "hold"
    sim.drop_vehicle("heliv")  # Heliv leaves: Marvin confirms with its camera
    assert _wait(lambda: world.vehicles["marvin"].task.kind == "goto_view")
    assert "heliv" not in centre.present


@pytest.mark.timeout(60)
def test_lockstep_waits_for_the_aiip_consumer(small_scenario, small_terrain):
    import threading

    from uav_sim.node import SimulationNode
    from uav_sim.world import World

    world = World(small_scenario, terrain=small_terrain, cameras={"heliv/ir"})
    with blackboard.Mesh("lockstep") as mesh:
        boards = {name: mesh.node(name) for name in world.vehicles}
        clock = mesh.node("sim")
        sim = SimulationNode(world, boards, clock, speed=None, step=0.5, sync_timeout=30.0)
        # No consumer has announced a view of this camera: nothing to wait for (a wait would
        # hit the test timeout, 30 s of sync_timeout).
        sensed = sim.step_once()
        assert sensed.frames
        sim._wait_for_consumers(sensed)
        # A consumer announces itself, then answers the next frame only later: the simulator
        # must not return before that answer.
        aiip = mesh.node("aiip-heliv-ir")
        aiip.write(keys.aiip_view("heliv", "ir"), {"t": 0.0}, blackboard.Channel.CONTROL)
        assert _wait(lambda: clock.read(keys.aiip_view("heliv", "ir")) is not None)
        sensed = sim.step_once()
        answered = threading.Event()

        def answer() -> None:
            time.sleep(0.3)
            answered.set()
            aiip.write(
                keys.aiip_view("heliv", "ir"),
                {"t": sensed.frames[-1].t},
                blackboard.Channel.CONTROL,
            )

        threading.Thread(target=answer, daemon=True).start()
        sim._wait_for_consumers(sensed)
        assert answered.is_set()
        rec = clock.read(keys.aiip_view("heliv", "ir"))
        assert rec.value["t"] >= sensed.frames[-1].t
