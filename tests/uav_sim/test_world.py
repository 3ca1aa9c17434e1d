from __future__ import annotations

import cv2
import numpy as np
import pytest

from comets_core.messages import Frame, Task
from uav_sim.world import World


@pytest.fixture(scope="module")
def world_factory(small_scenario, small_terrain):
    def make(**kw):
        return World(small_scenario, terrain=small_terrain, **kw)

    return make


def test_step_emits_poses_readings_and_frames(world_factory):
    w = world_factory(cameras={"heliv/ir", "heliv/visual"})
    fire = w.fire_positions()[0]
    w.set_task(
        Task(
            t=0, uav="heliv", kind="observe", waypoints=np.array([fire + [-30, 0, 30]]), target=fire
        )
    )
    out = w.step(4.0)
    assert out.t == pytest.approx(4.0)
    assert {p.uav for p in out.poses} == {"marvin", "heliv", "karma"}
    assert sum(p.uav == "marvin" for p in out.poses) == 20  # 5 Hz
    assert [r.t for r in out.readings] == pytest.approx([2.0, 4.0])
    cams = sorted({(f.uav, f.cam) for f in out.frames})
    assert cams == [("heliv", "ir"), ("heliv", "visual")]
    f = out.frames[-1]
    back = Frame.from_dict(f.to_dict())  # every message validates
    img = cv2.imdecode(np.frombuffer(back.jpeg, np.uint8), cv2.IMREAD_UNCHANGED)
    assert img.shape[:2] == (240, 320)
    mask = cv2.imdecode(np.frombuffer(back.truth_mask, np.uint8), cv2.IMREAD_GRAYSCALE)
    assert mask.shape == (240, 320)
    assert back.pose.true_position is not None


def test_same_seed_same_mission(world_factory):
    def run(seed):
        w = world_factory(seed=seed, cameras=False)
        w.set_task(
            Task(
                t=0,
                uav="marvin",
                kind="search",
                waypoints=np.array([[40.0, 40.0, 190.0], [-40, 40, 190]]),
            )
        )
        out = w.step(20.0)
        return np.array([p.position for p in out.poses]), [r.value for r in out.readings]

    a, b, c = run(1), run(1), run(2)
    assert np.array_equal(a[0], b[0]) and a[1] == b[1]
    assert not np.array_equal(a[0], c[0])


def test_inactive_vehicle_neither_moves_nor_senses(world_factory):
    w = world_factory(cameras=False)
    w.set_active("marvin", False)
    before = w.vehicles["marvin"].state.position.copy()
    out = w.step(3.0)
    assert not any(p.uav == "marvin" for p in out.poses) and not out.readings
    assert np.array_equal(w.vehicles["marvin"].state.position, before)


def test_bad_arguments(world_factory):
    w = world_factory(cameras=False)
    with pytest.raises(ValueError, match="dt"):
        w.step(-1.0)
    with pytest.raises(KeyError, match="zeppelin"):
        w.set_task(Task(t=0, uav="zeppelin", kind="idle"))


def test_motion_blur_during_a_gimbal_slew(small_scenario, small_terrain):
    import math

    from uav_sim.world import motion_blur

    w = World(small_scenario, terrain=small_terrain, cameras=False)
    info = w.vehicles["heliv"].model.camera("visual").info
    R0, _ = w.true_camera_pose("heliv", "visual")
    img = w.frame("heliv", "visual")
    sharp = cv2.imdecode(np.frombuffer(img.jpeg, np.uint8), cv2.IMREAD_COLOR)
    from comets_core.frames import rot_z

    R1 = rot_z(math.radians(3.0)) @ R0  # 3° of pan between frames
    blurred = motion_blur(sharp, info, R0, R1, 0.5)
    still = motion_blur(sharp, info, R0, R0, 0.5)
    assert still is sharp
    grad = lambda im: np.abs(np.diff(im.astype(float), axis=1)).mean()  # noqa: E731
    assert grad(blurred) < 0.8 * grad(sharp)
    with pytest.raises(ValueError, match="exposure"):
        World(small_scenario, terrain=small_terrain, exposure=-1.0)


def test_frames_are_reproducible_from_the_seed(small_scenario, small_terrain):
    def frames(seed):
        w = World(small_scenario, terrain=small_terrain, seed=seed, cameras={"heliv/ir"})
        return [f.jpeg for f in w.step(1.5).frames]

    a, b, c = frames(5), frames(5), frames(6)
    assert len(a) == 3 and a == b and a != c


def test_returning_vehicle_does_not_burst(world_factory):
    w = world_factory(cameras=False)
    w.set_active("marvin", False)
    w.step(10.0)
    w.set_active("marvin", True)
    out = w.step(2.0)
    assert sum(p.uav == "marvin" for p in out.poses) == 10  # 5 Hz, no catch-up burst
    assert len(out.readings) == 1
