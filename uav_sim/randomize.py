"""Randomized variants of a scenario for Monte Carlo evaluation (``comets evaluate``).

The distribution (docs/mission.md, "Evaluation"), every draw from the one generator given:

* **fires**: zero to three (uniform); radius U(0.3, 1.5) m, flames scaled with the radius
  (the base fire's height/radius ratio), intensity U(0.2, 1) × the base fire's (Lousã's);
  placed inside the area ``edge_margin`` m from its edges, ``fire_separation`` m apart (less
  in a small area, at least 20 m); with
  probability ``near_distractor`` a fire stands ``5..20`` m from a random distractor (else at
  least 20 m from every distractor); with probability ``late_start`` a fire starts at
  U(0, ``latest_start``) s (the mission's patrol budget minus its revisit period), else at 0.
* **distractors**: the base's, each moved by up to ``distractor_jitter`` m.
* **wind**: speed U(0, ``max_wind``) (default the airship's 3 m/s airspeed: stronger wind would
  measure the airship's drift, not the perception system), any direction.
* **sun**: elevation U(10°, 70°), azimuth the base's ± ``sun_jitter``.
* a fresh seed for every random stream (relief, texture, sensors, navigation errors).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from uav_sim.scenario import Fire, Scenario

RADIUS_RANGE = (0.3, 1.5)  # m
INTENSITY_RANGE = (0.2, 1.0)  # × the base fire's
NEAR_DISTRACTOR_RANGE = (5.0, 20.0)  # m
SUN_ELEVATION_RANGE = (math.radians(10.0), math.radians(70.0))
MAX_FIRES = 3
AIRSHIP_MAX_WIND = 3.0  # m/s, Karma's airspeed (uav_sim.vehicles)


def _place(
    rng: np.random.Generator,
    lo: np.ndarray,
    hi: np.ndarray,
    distractors: np.ndarray,
    placed: list[np.ndarray],
    *,
    near: bool,
    separation: float,
) -> np.ndarray:
    for _ in range(2000):
        if near and len(distractors):
            anchor = distractors[rng.integers(len(distractors))]
            r = rng.uniform(*NEAR_DISTRACTOR_RANGE)
            a = rng.uniform(0.0, 2 * math.pi)
            p = anchor + r * np.array([math.cos(a), math.sin(a)])
        else:
            p = rng.uniform(lo, hi)
        if np.any(p < lo) or np.any(p > hi):
            continue
        if len(distractors):
            d = float(np.min(np.hypot(*(distractors - p).T)))
            if d < NEAR_DISTRACTOR_RANGE[0] or (not near and d < NEAR_DISTRACTOR_RANGE[1]):
                continue
        if placed and min(float(np.hypot(*(q - p))) for q in placed) < separation:
            continue
        return p
    raise ValueError("no place for a fire: relax the margins")


def randomized_scenario(
    base: Scenario,
    rng: np.random.Generator,
    *,
    latest_start: float = 0.0,
    edge_margin: float = 40.0,
    fire_separation: float = 60.0,
    distractor_jitter: float = 15.0,
    near_distractor: float = 0.3,
    late_start: float = 0.3,
    max_wind: float = AIRSHIP_MAX_WIND,
    sun_jitter: float = math.radians(30.0),
    n_fires: int | None = None,
) -> Scenario:
    """A seeded variant of ``base`` (module docstring). Distances in metres, angles in rad.

    ``n_fires`` fixes the number of fires (default: drawn from 0..3).
    """
    area = base.area
    lo = np.array([area.e_min + edge_margin, area.n_min + edge_margin])
    hi = np.array([area.e_max - edge_margin, area.n_max - edge_margin])
    if np.any(hi <= lo):
        raise ValueError(f"area too small for an edge margin of {edge_margin} m")
    if not base.fires:
        raise ValueError("the base scenario needs a fire (its size and intensity are the scale)")
    ref = base.fires[0]
    distractors = tuple(
        replace(
            d,
            position=d.position + (j := rng.uniform(-distractor_jitter, distractor_jitter, 2)),
            polygon=None if d.polygon is None else d.polygon + j,
        )
        for d in base.distractors
    )
    where = np.array([d.position for d in distractors]).reshape(-1, 2)
    count = int(rng.integers(0, MAX_FIRES + 1)) if n_fires is None else int(n_fires)
    # a small area still takes three fires (one alarm each: twice the match radius apart)
    separation = min(fire_separation, max(20.0, float(np.min(hi - lo)) / 3.0))
    fires: list[Fire] = []
    placed: list[np.ndarray] = []
    for k in range(count):
        near = bool(rng.random() < near_distractor)
        p = _place(rng, lo, hi, where, placed, near=near, separation=separation)
        placed.append(p)
        radius = float(rng.uniform(*RADIUS_RANGE))
        start = 0.0
        if latest_start > 0 and rng.random() < late_start:
            start = float(rng.uniform(0.0, latest_start))
        fires.append(
            replace(
                ref,
                name=f"fire{k}",
                position=p,
                radius=radius,
                flame_height=ref.flame_height * radius / ref.radius,
                intensity=ref.intensity * float(rng.uniform(*INTENSITY_RANGE)),
                start=start,
            )
        )
    speed = rng.uniform(0.0, max_wind)
    heading = rng.uniform(0.0, 2 * math.pi)
    return replace(
        base,
        seed=int(rng.integers(0, 2**31 - 1)),
        fires=tuple(fires),
        distractors=distractors,
        wind=np.array([speed * math.sin(heading), speed * math.cos(heading)]),
        sun_azimuth=(base.sun_azimuth + rng.uniform(-sun_jitter, sun_jitter)) % (2 * math.pi),
        sun_elevation=float(rng.uniform(*SUN_ELEVATION_RANGE)),
    )
