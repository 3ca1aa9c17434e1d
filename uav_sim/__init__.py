"""Simulated world, heterogeneous UAVs, their sensors and renderer, and the control centre.

See docs/sim.md. The names below are the package's public surface, loaded on first use
(``lazy_loader``, as scikit-image does: importing the package stays cheap and free of import
cycles with the appearance model)::

    from uav_sim import World, ControlCentre, load_scenario
"""

import lazy_loader as lazy

__getattr__, __dir__, __all__ = lazy.attach(
    __name__,
    submod_attrs={
        "control_centre": ["ControlCentre", "lawnmower"],
        "control_config": ["ControlCentreConfig"],
        "recorded": ["RecordedFrames", "read_pose_log"],
        "render": ["Renderer"],
        "scenario": ["Scenario", "ScenarioError", "load_scenario"],
        "vehicles": ["vehicle_model"],
        "world": ["Sensed", "World"],
    },
)
