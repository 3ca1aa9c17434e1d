"""The AIIP pipeline and node on simulated frames: measures near the true fire, lockstep acks."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from aiip.detector import FireDetector
from aiip.node import AiipNode
from aiip.pipeline import FrameError, FrameProcessor, decode_frame
from blackboard import Channel, Mesh
from comets_core import keys
from comets_core.lockstep import StepBarrier, progress_key
from comets_core.messages import Measures, Task, View
from uav_sim.world import World


@pytest.fixture(scope="module")
def ir_frames() -> tuple[World, list]:
    """Heliv's IR frames while it approaches a view of the lousa fire."""
    world = World("lousa", seed=3, cameras={"heliv/ir"})
    fire = world.fire_positions()[0]
    world.set_task(
        Task(
            t=0.0,
            uav="heliv",
            kind="goto_view",
            waypoints=np.array([[fire[0] - 60, fire[1] - 40, fire[2] + 50]]),
            target=fire,
        )
    )
    frames = []
    for _ in range(130):
        frames += world.step(1.0).frames
    return world, frames[-8:]


def test_pipeline_geolocates_the_fire(ir_frames: tuple[World, list]) -> None:
    world, frames = ir_frames
    fire = world.fire_positions()[0]
    proc = FrameProcessor(FireDetector.load("ir"), world.dem)
    seen = 0
    for k, frame in enumerate(frames):
        result = proc.process(frame, k)
        assert 0.9 < result.measures.pd < 1.0 and 0.0 < result.measures.pf < 0.1
        assert result.view.frame_seq == k and result.view.camera.kind == "ir"
        for m in result.measures.measures:
            err = m.position - fire
            # inside the measure's own 3-sigma ellipsoid (Mahalanobis, 3 dof, 99.7 %: 14.2)
            assert err @ np.linalg.solve(m.cov, err) < 14.2
            seen += 1
        Measures.from_dict(result.measures.to_dict())  # valid messages
        View.from_dict(result.view.to_dict())
    assert seen >= len(frames) - 1


def test_corrupt_jpeg_is_a_clear_error(ir_frames: tuple[World, list]) -> None:
    _, frames = ir_frames
    bad = frames[0].__class__(**{**frames[0].__dict__, "jpeg": b"\xff\xd8not a jpeg"})
    with pytest.raises(FrameError, match="corrupt JPEG"):
        decode_frame(bad)


def test_node_publishes_and_acks_steps(ir_frames: tuple[World, list]) -> None:
    world, frames = ir_frames
    proc = FrameProcessor(FireDetector.load("ir"), world.dem)
    with Mesh("t-aiip") as mesh:
        sim, aiip_bb, dacle = mesh.node("sim"), mesh.node("aiip-heliv-ir"), mesh.node("dacle")
        frame_key = keys.uav_frame("heliv", "ir")
        sim_barrier = StepBarrier(sim, "sim", upstream=())
        node = AiipNode(
            aiip_bb,
            "heliv",
            "ir",
            proc,
            barrier=StepBarrier(aiip_bb, "aiip-heliv-ir", upstream=["sim"]),
        ).start()
        got: list = []
        done = threading.Event()

        def on_measures(rec):
            got.append(rec)
            if len(got) == 3:
                done.set()

        dacle.watch(keys.aiip_measures("heliv", "ir"), on_measures)
        acks: list = []
        dacle.watch(progress_key("aiip-heliv-ir"), acks.append)
        for k, frame in enumerate(frames[:3]):
            seq = sim.write(frame_key, frame.to_dict(), Channel.BULK)
            sim_barrier.wrote(frame_key, seq, sim.incarnation)
            sim_barrier.ack(k, frame.t)
        assert done.wait(10.0)
        waiter = StepBarrier(dacle, "dacle", upstream=["aiip-heliv-ir"])
        for rec in got:
            waiter.processed(rec.key, rec.seq, rec.incarnation)
        waiter.processed(keys.aiip_view("heliv", "ir"), 1 << 30, got[0].incarnation)
        assert waiter.wait(2, timeout=10.0)  # the AIIP acknowledged all three steps
        assert node.frames_processed == 3 and node.frames_failed == 0
        assert all(Measures.from_dict(r.value).uav == "heliv" for r in got)
        node.stop()
        waiter.close()
        sim_barrier.close()
