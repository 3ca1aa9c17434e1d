"""``comets bench sim``: the simulator's renderer and stepping speed (issue 6 acceptance).

Rows (ratio = value / baseline, both measured in this run):

- ``render 320x240 ms``: one visual frame of Heliv over the lousa terrain, ray casting plus
  scene layers plus the appearance model, vs the naive per-pixel march of the same 76,800 rays
  (:func:`comets_core.dem.intersect_rays`, march + bracketed refinement);
- ``render 320x240 ms vs remap``: the same frame against one 4-channel ``cv2.remap`` of that
  size (the floor of any per-pixel lookup);
- ``render ir 320x240 ms``: the infrared camera, same baseline as the first row;
- ``cast 320x240 ms``: the geometry stage alone (coarse march + Newton + fallback);
- ``mission x realtime``: simulated seconds per wall second of the lousa world with Heliv's two
  cameras at 2 Hz, Karma's stereo at 0.5 Hz and the fire sensor, vs real time (1.0).
"""

from __future__ import annotations

import math
import time

import cv2
import numpy as np

from benchmarks.harness import Row, time_per_call


def _view(world, uav: str, cam: str):
    from comets_core.frames import camera_pose, pan_tilt_towards

    info = world.vehicles[uav].model.camera(cam).info
    fire = world.fire_positions()[0]
    pos = fire + np.array([-35.0, -25.0, 35.0])
    att = np.array([0.02, -0.03, math.atan2(25.0, 35.0)])
    pan, tilt = pan_tilt_towards(pos, att, fire)
    return camera_pose(pos, att, float(pan), float(tilt), info)


def run(quick: bool) -> list[Row]:
    from comets_core.dem import intersect_rays
    from uav_sim.world import World

    min_time = 0.3 if quick else 1.5
    world = World("lousa", cameras=False)
    rng = np.random.default_rng(0)
    rows = []

    vis = world.renderer("heliv", "visual")
    R, C = _view(world, "heliv", "visual")
    t_render = time_per_call(lambda: vis.render(R, C, 0.0, rng), min_time=min_time)
    t_cast = time_per_call(lambda: vis.cast(R, C), min_time=min_time)
    rays = vis.rays_cam.reshape(-1, 3) @ R.T
    origins = np.broadcast_to(C, rays.shape)
    t_march = time_per_call(
        lambda: intersect_rays(world.dem, origins, rays), min_time=min_time, repeat=3
    )
    img4 = np.ascontiguousarray(np.dstack([world.terrain.heights.data] * 4))
    mx = np.random.default_rng(1).uniform(0, 500, (240, 320)).astype(np.float32)
    my = np.random.default_rng(2).uniform(0, 500, (240, 320)).astype(np.float32)
    t_remap = time_per_call(lambda: cv2.remap(img4, mx, my, cv2.INTER_LINEAR), min_time=min_time)
    rows.append(
        Row.compare(
            "render 320x240 ms",
            t_render * 1e3,
            "ms",
            "naive march (dem.intersect_rays)",
            t_march * 1e3,
        )
    )
    rows.append(
        Row.compare(
            "render 320x240 ms vs remap",
            t_render * 1e3,
            "ms",
            "cv2.remap 4ch 320x240",
            t_remap * 1e3,
        )
    )
    ir = world.renderer("heliv", "ir")
    R2, C2 = _view(world, "heliv", "ir")
    t_ir = time_per_call(lambda: ir.render(R2, C2, 0.0, rng), min_time=min_time)
    rows.append(
        Row.compare(
            "render ir 320x240 ms",
            t_ir * 1e3,
            "ms",
            "naive march (dem.intersect_rays)",
            t_march * 1e3,
        )
    )
    rows.append(
        Row.compare(
            "cast 320x240 ms", t_cast * 1e3, "ms", "naive march (dem.intersect_rays)", t_march * 1e3
        )
    )

    # Whole-world stepping with cameras on.
    from comets_core.messages import Task

    w = World("lousa", cameras={"heliv/ir", "heliv/visual", "karma/left", "karma/right"})
    fire = w.fire_positions()[0]
    w.set_task(
        Task(
            t=0.0,
            uav="heliv",
            kind="observe",
            waypoints=np.array([fire + [-40.0, 0.0, 35.0]]),
            target=fire,
        )
    )
    w.set_task(
        Task(
            t=0.0,
            uav="marvin",
            kind="search",
            waypoints=np.array([[-100.0, 100.0, 240.0], [80.0, 100.0, 240.0]]),
        )
    )
    sim_s = 10.0 if quick else 60.0
    start = time.perf_counter()
    while w.t < sim_s:
        w.step(1.0)
    wall = time.perf_counter() - start
    rows.append(Row.compare("mission x realtime", sim_s / wall, "x", "real time", 1.0))
    return rows
