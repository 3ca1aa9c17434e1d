"""Small generated scenarios shared by the uav_sim tests (no file from outside the repo)."""

from __future__ import annotations

import copy
from typing import Any

import pytest

from uav_sim.scenario import Scenario, parse_scenario
from uav_sim.terrain import TerrainRasters, build_terrain

BASE_DOC: dict[str, Any] = {
    "scenario": {"name": "small", "seed": 11},
    "area": {
        "utm_zone": 29,
        "origin_e": 564627.0,
        "origin_n": 4443961.0,
        "e_min": -60.0,
        "e_max": 60.0,
        "n_min": -60.0,
        "n_max": 60.0,
    },
    "terrain": {
        "base_height": 150.0,
        "relief_std": 3.0,
        "relief_scale": 60.0,
        "slope": [0.05, -0.03],
        "margin": 120.0,
    },
    "sun": {"azimuth_deg": 180.0, "elevation_deg": 50.0},
    "cover": [
        {"name": "apron", "kind": "concrete", "polygon": [[-50, -50], [-20, -50], [-20, -20]]},
    ],
    "fires": [
        {
            "name": "f",
            "position": [5.0, -3.0],
            "radius": 1.5,
            "flame_height": 0.0,
            "intensity": 5000.0,
            "flicker": 0.0,
        },
    ],
    "distractors": [],
    "vehicles": [
        {"name": "marvin", "type": "marvin", "start": [-30.0, -30.0, 30.0]},
        {"name": "heliv", "type": "heliv", "start": [-35.0, -30.0, 30.0]},
        {"name": "karma", "type": "karma", "start": [-40.0, -30.0, 40.0]},
    ],
}


def make_doc(**changes: Any) -> dict[str, Any]:
    """A deep copy of the base document with top-level tables replaced."""
    doc = copy.deepcopy(BASE_DOC)
    doc.update(copy.deepcopy(changes))
    return doc


@pytest.fixture(scope="session")
def small_scenario() -> Scenario:
    return parse_scenario(make_doc())


@pytest.fixture(scope="session")
def small_terrain(small_scenario: Scenario) -> TerrainRasters:
    return build_terrain(small_scenario)
