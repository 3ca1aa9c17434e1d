"""``comets bench sim``: the simulator's renderer and stepping speed (docs/sim.md, figures).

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

The machine is shared (2 cores, other jobs): each timed function and its baseline are timed
call by call in interleaved rounds and the fastest call is kept (the uncontended cost).
"""

from __future__ import annotations

import math
import time

import cv2
import numpy as np

from benchmarks.harness import Row


def _best_of(fns: dict[str, object], rounds: int, calls: int) -> dict[str, float]:
    """Seconds per call: the fastest of ``rounds × calls`` single calls, interleaved by round.

    On a shared machine the minimum is the cost without contention; the functions and their
    baselines go through the same rounds, so a busy spell hits them alike.
    """
    for fn in fns.values():
        fn()  # warm caches and lazy imports
    best = {k: float("inf") for k in fns}
    for _ in range(rounds):
        for k, fn in fns.items():
            for _ in range(calls):
                start = time.perf_counter()
                fn()
                best[k] = min(best[k], time.perf_counter() - start)
    return best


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

    world = World("lousa", cameras=False)
    rng = np.random.default_rng(0)
    rows = []

    vis = world.renderer("heliv", "visual")
    R, C = _view(world, "heliv", "visual")
    ir = world.renderer("heliv", "ir")
    R2, C2 = _view(world, "heliv", "ir")
    rays = vis.rays_cam.reshape(-1, 3) @ R.T
    origins = np.broadcast_to(C, rays.shape)
    img4 = np.ascontiguousarray(np.dstack([world.terrain.heights.data] * 4))
    mx = np.random.default_rng(1).uniform(0, 500, (240, 320)).astype(np.float32)
    my = np.random.default_rng(2).uniform(0, 500, (240, 320)).astype(np.float32)
    best = _best_of(
        {
            "render": lambda: vis.render(R, C, 0.0, rng),
            "ir": lambda: ir.render(R2, C2, 0.0, rng),
            "cast": lambda: vis.cast(R, C),
            "remap": lambda: cv2.remap(img4, mx, my, cv2.INTER_LINEAR),
        },
        rounds=3 if quick else 10,
        calls=10 if quick else 30,
    )
    t_march = _best_of(
        {"march": lambda: intersect_rays(world.dem, origins, rays)}, rounds=1, calls=2
    )["march"]
    naive = "naive march (dem.intersect_rays)"
    rows.append(Row.compare("render 320x240 ms", best["render"] * 1e3, "ms", naive, t_march * 1e3))
    rows.append(
        Row.compare(
            "render 320x240 ms vs remap",
            best["render"] * 1e3,
            "ms",
            "cv2.remap 4ch 320x240",
            best["remap"] * 1e3,
        )
    )
    rows.append(Row.compare("render ir 320x240 ms", best["ir"] * 1e3, "ms", naive, t_march * 1e3))
    rows.append(Row.compare("cast 320x240 ms", best["cast"] * 1e3, "ms", naive, t_march * 1e3))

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
