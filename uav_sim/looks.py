"""Simulated looks at small fires: frames of one camera at many distances and angles.

For the P_D-against-pixels curve (:mod:`aiip.pixels_on_target`): a fire of radius U(0.2, 1.5)
m (flames 5/3 of the radius) on the scenario's terrain, seen by a camera of a vehicle preset
from U(25, 160) m away, U(8, 70)° above the horizon, aimed within a few pixels of the fire.
Each look returns the rendered image (after the camera's JPEG round trip) and its truth mask.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from comets_core.frames import camera_pose, pan_tilt_towards
from uav_sim.appearance import jpeg_roundtrip
from uav_sim.scenario import load_scenario
from uav_sim.vehicles import vehicle_model
from uav_sim.world import World


def small_fire_looks(
    n: int, *, vehicle: str = "heliv", cam: str = "ir", seed: int = 0, scenario: str = "lousa"
) -> tuple[list[np.ndarray], list[np.ndarray], list[dict[str, float]]]:
    """``n`` looks (images, truth masks, geometry: radius, distance, elevation in rad)."""
    rng = np.random.default_rng(seed)
    base = load_scenario(scenario)
    ref = base.fires[0]
    model = vehicle_model(vehicle)
    setup = model.camera(cam)
    images, truths, geometry = [], [], []
    world = None
    for k in range(n):
        if k % 25 == 0:  # a new fire size every 25 looks (a World per size: its fire is fixed)
            radius = float(rng.uniform(0.2, 1.5))
            fire = replace(ref, radius=radius, flame_height=radius * 5.0 / 3.0, flicker=0.0)
            sc = replace(base, fires=(fire,), distractors=(), seed=int(rng.integers(2**31)))
            world = World(sc, cameras=False, terrain=None if world is None else world.terrain)
        centre = world.fires[0].centre
        d = float(rng.uniform(25.0, 160.0))
        el = math.radians(float(rng.uniform(8.0, 70.0)))
        az = float(rng.uniform(0.0, 2 * math.pi))
        pos = centre + d * np.array(
            [math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)]
        )
        aim = centre + np.array([*rng.normal(0.0, 0.02 * d, 2), 0.5 * fire.flame_height])
        att = np.zeros(3)
        pan, tilt = pan_tilt_towards(pos, att, aim, setup.info)
        R, C = camera_pose(pos, att, float(pan), float(tilt), setup.info)
        from uav_sim.render import Renderer

        rendered = Renderer(world.terrain, world.fires, setup.info).render(R, C, 1.0, rng)
        images.append(jpeg_roundtrip(rendered.image, setup.quality))
        truths.append(rendered.fire_mask)
        geometry.append({"radius": radius, "distance": d, "elevation": el})
    return images, truths, geometry
