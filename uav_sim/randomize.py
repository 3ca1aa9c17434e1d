"""Randomized variants of a scenario for Monte Carlo evaluation (``comets evaluate``).

A variant moves the fires and distractors, changes the wind, the sun and every random stream,
and keeps the area, the terrain model and the fleet. The wind stays below the slowest vehicle's
airspeed (Karma, 3 m/s; Marvin flies at 5 m/s): stronger wind would measure the airship's
drift and the searcher's stall, not the perception system. Fires are kept inside the area (away from
its edges, where the sweep sees them only obliquely) and away from the UV distractors, so that
"one fire is one alarm" is a question for the perception system, not a coin flip of placement.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from uav_sim.scenario import Scenario


def randomized_scenario(
    base: Scenario,
    rng: np.random.Generator,
    *,
    edge_margin: float = 40.0,
    fire_separation: float = 60.0,
    distractor_jitter: float = 15.0,
    max_wind: float = 2.5,
    sun_jitter: float = math.radians(30.0),
) -> Scenario:
    """A seeded variant of ``base`` (module docstring). Distances in metres, angles in rad."""
    area = base.area
    lo = np.array([area.e_min + edge_margin, area.n_min + edge_margin])
    hi = np.array([area.e_max - edge_margin, area.n_max - edge_margin])
    if np.any(hi <= lo):
        raise ValueError(f"area too small for an edge margin of {edge_margin} m")
    distractors = tuple(
        replace(
            d,
            position=d.position + rng.uniform(-distractor_jitter, distractor_jitter, 2),
            polygon=None
            if d.polygon is None
            else d.polygon + rng.uniform(-distractor_jitter, distractor_jitter, 2),
        )
        for d in base.distractors
    )
    uv = np.array([d.position for d in distractors if "uv" in d.sensors]).reshape(-1, 2)
    fires = []
    placed: list[np.ndarray] = []
    for fire in base.fires:
        for _ in range(1000):
            p = rng.uniform(lo, hi)
            others = np.vstack([uv, *placed]) if placed else uv
            if len(others) == 0 or np.min(np.hypot(*(others - p).T)) >= fire_separation:
                break
        else:
            raise ValueError("no place for a fire away from the distractors: relax the margins")
        placed.append(p[None])
        fires.append(replace(fire, position=p))
    speed = rng.uniform(0.0, max_wind)
    heading = rng.uniform(0.0, 2 * math.pi)
    return replace(
        base,
        seed=int(rng.integers(0, 2**31 - 1)),
        fires=tuple(fires),
        distractors=distractors,
        wind=np.array([speed * math.sin(heading), speed * math.cos(heading)]),
        sun_azimuth=(base.sun_azimuth + rng.uniform(-sun_jitter, sun_jitter)) % (2 * math.pi),
    )
