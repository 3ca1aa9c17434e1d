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
    from uav_sim.node import ControlCentreNode, SimulationNode
    from uav_sim.world import World

    world = World(small_scenario, terrain=small_terrain, cameras={"heliv/ir"})
    with blackboard.Mesh("simtest") as mesh:
        boards = {name: mesh.node(name) for name in world.vehicles}
        sim = SimulationNode(world, boards, mesh.node("sim"), speed=20.0, step=0.2)
        s = small_scenario
        centre = ControlCentre(
            s.area, world.ground_height, {v.name: v.type for v in s.vehicles}, search_spacing=30.0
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
    assert pose.true_position is not None and pose.cov.shape == (8, 8)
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


def test_lockstep_waits_for_the_aiip_consumer(small_scenario, small_terrain):
    from uav_sim.node import SimulationNode
    from uav_sim.world import World

    world = World(small_scenario, terrain=small_terrain, cameras={"heliv/ir"})
    with blackboard.Mesh("lockstep") as mesh:
        boards = {name: mesh.node(name) for name in world.vehicles}
        sim = SimulationNode(
            world, boards, mesh.node("sim"), speed=None, step=0.5, sync_timeout=0.3
        )
        aiip = mesh.node("aiip-heliv-ir")
        # A consumer that has announced itself but then stops answering: each step waits for
        # it (bounded by sync_timeout), so the world advances ~0.5 s per 0.3 s of wall time.
        aiip.write(keys.aiip_view("heliv", "ir"), {"t": 0.0}, blackboard.Channel.CONTROL)
        assert _wait(lambda: mesh.node("sim").read(keys.aiip_view("heliv", "ir")) is not None)
        sim.start()
        time.sleep(1.5)
        slow_t = world.t
        # Now the consumer keeps up: it answers every frame at once.
        watch = aiip.watch(
            keys.uav_frame("heliv", "ir"),
            lambda rec: aiip.write(
                keys.aiip_view("heliv", "ir"), {"t": rec.value["t"]}, blackboard.Channel.CONTROL
            ),
        )
        t_start = world.t
        time.sleep(1.5)
        fast_dt = world.t - t_start
        watch.close()
        sim.stop()
    assert slow_t < 5.0  # about 0.5 s of mission per 0.3 s wait, at most
    assert fast_dt > 2 * slow_t
