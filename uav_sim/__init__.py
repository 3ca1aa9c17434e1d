"""Simulated world, heterogeneous UAVs, their sensors and renderer, and the control centre.

See docs/sim.md. The main entry points are re-exported lazily (importing the package stays
cheap and free of import cycles with the appearance model)::

    from uav_sim import World, ControlCentre, load_scenario
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

_EXPORTS = {
    "World": "uav_sim.world",
    "Sensed": "uav_sim.world",
    "ControlCentre": "uav_sim.control_centre",
    "lawnmower": "uav_sim.control_centre",
    "load_scenario": "uav_sim.scenario",
    "Scenario": "uav_sim.scenario",
    "ScenarioError": "uav_sim.scenario",
    "Renderer": "uav_sim.render",
    "RecordedFrames": "uav_sim.recorded",
    "read_pose_log": "uav_sim.recorded",
    "vehicle_model": "uav_sim.vehicles",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'uav_sim' has no attribute {name!r}")
    return getattr(import_module(module), name)
