"""Frames cut and scaled by the image channel carry their own intrinsics: the AIIP geolocates
them as it would the full frame (paper §2.2, §3.2)."""

from __future__ import annotations

import numpy as np
import pytest

from aiip.detector import FireDetector
from aiip.pipeline import FrameProcessor
from comets_core import frames
from comets_core.messages import Frame, Task
from uav_sim.frame_encoding import encode_to_budget, reframe_camera, reframe_image
from uav_sim.image_channel import Rung
from uav_sim.world import RawFrame, World

RUNGS = {
    "full": Rung(75),
    "half": Rung(75, 0.5),
    "crop": Rung(75, 1.0, 0.6),
    "crop-half": Rung(40, 0.5, 0.6),
}


@pytest.fixture(scope="module")
def raw_frames() -> tuple[World, list[RawFrame]]:
    """Heliv's IR camera looking at the lousa fire, frames uncompressed (a channel's gate)."""
    world = World("lousa", seed=3, cameras={"heliv/ir"})
    world.frame_gates[("heliv", "ir")] = lambda t: True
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
    raws: list[RawFrame] = []
    for _ in range(130):
        sensed = world.step(1.0)
        assert not sensed.frames  # a gated camera's frames come raw only
        raws += sensed.raw_frames
    return world, raws[-6:]


def _frame(raw: RawFrame, rung: Rung) -> Frame:
    enc = encode_to_budget(raw.image, raw.camera, (rung,), float("inf"))
    return Frame(raw.t, raw.uav, raw.cam, enc.jpeg, rung.quality, enc.camera, raw.pose)


@pytest.mark.parametrize("name", ["half", "crop", "crop-half"])
def test_reframed_intrinsics_project_a_point_where_the_image_shows_it(name: str) -> None:
    from uav_sim.vehicles import vehicle_model

    info = vehicle_model("heliv").camera("visual").info
    rung = RUNGS[name]
    small = reframe_camera(info, rung)
    rng = np.random.default_rng(1)
    pts_cam = np.column_stack([rng.uniform(-3, 3, (50, 2)), rng.uniform(20, 60, 50)])
    R, C = np.eye(3), np.zeros(3)
    full_px, _ = frames.project(pts_cam, R, C, info.K, info.dist)
    small_px, _ = frames.project(pts_cam, R, C, small.K, small.dist)
    w, h = round(info.width * rung.crop), round(info.height * rung.crop)
    x0, y0 = (info.width - w) // 2, (info.height - h) // 2
    sx, sy = small.width / w, small.height / h
    expected = np.column_stack(
        [(full_px[:, 0] - x0 + 0.5) * sx - 0.5, (full_px[:, 1] - y0 + 0.5) * sy - 0.5]
    )
    np.testing.assert_allclose(small_px, expected, atol=1e-9)
    # the image agrees: a bright pixel lands where the intrinsics say
    img = np.zeros((info.height, info.width), np.uint8)
    img[100:104, 200:204] = 255  # centre (201.5, 101.5)
    out = reframe_image(img, rung)
    vs, us = np.nonzero(out > 64)
    centre = np.array([(201.5 - x0 + 0.5) * sx - 0.5, (101.5 - y0 + 0.5) * sy - 0.5])
    np.testing.assert_allclose([us.mean(), vs.mean()], centre, atol=0.35)


def test_geolocation_from_a_reduced_frame_matches_the_full_one(
    raw_frames: tuple[World, list[RawFrame]],
) -> None:
    world, raws = raw_frames
    fire = world.fire_positions()[0]
    proc = FrameProcessor(FireDetector.load("ir"), world.dem)
    for raw in raws:
        assert raw.tracking  # the gimbal looks at the task's target: the ROI is centred
        found = {}
        for name, rung in RUNGS.items():
            result = proc.process(_frame(raw, rung), 0)
            assert result.view.camera.width == round(320 * rung.crop * rung.scale)
            ms = result.measures.measures
            if ms:
                found[name] = min(ms, key=lambda m: np.linalg.norm(m.position[:2] - fire[:2]))
        assert "full" in found and "half" in found and "crop" in found, sorted(found)
        ref = found["full"].position
        for name, m in found.items():
            # the same flame base, within the measures' own spread: a wrong principal point or
            # focal length would move it by tens of metres at this range
            err = m.position - ref
            assert np.linalg.norm(err[:2]) < 3.0, (name, err)
            assert np.linalg.norm(m.position[:2] - fire[:2]) < 10.0, (name, m.position, fire)
        # the cropped frame at full resolution sees the same pixels: nearly the same measure
        assert np.linalg.norm(found["crop"].position - ref) < 0.5
