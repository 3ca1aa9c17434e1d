"""A confirmer that dwelt at one viewpoint looks again from another side, then gives up."""

from __future__ import annotations

import numpy as np

from comets_core.messages import Event, Pose
from uav_sim.control_centre import ControlCentre
from uav_sim.control_config import ControlCentreConfig
from uav_sim.scenario import Area


def _pose(uav: str, p: np.ndarray, t: float) -> Pose:
    return Pose(t, uav, np.asarray(p, float), np.zeros(3), 0.0, 0.0, np.eye(8))


def test_revisit_then_unresolved() -> None:
    area = Area(29, True, 0.0, 0.0, 0.0, 200.0, 0.0, 200.0)
    cc = ControlCentre(
        area,
        lambda e, n: np.zeros_like(np.asarray(e, float)),
        {"marvin": "marvin", "heliv": "heliv"},
        ControlCentreConfig(revisit_after=10.0, max_looks=2),
    )
    cc.start(0.0)
    cc.on_event(Event(1.0, "detected", 1, np.array([100.0, 100.0, 0.0]), 0.8))
    assert cc.stage == "confirmation" and cc.confirming == 1
    first = cc.tasks["heliv"].waypoints[-1]
    assert cc.on_pose(_pose("heliv", first, 2.0)) == []  # arrived
    tasks = cc.on_pose(_pose("heliv", first, 13.0))  # dwelt 11 s: another side
    assert len(tasks) == 1 and tasks[0].kind == "goto_view"
    second = tasks[0].waypoints[-1]
    target = np.array([100.0, 100.0])
    angle = np.degrees(np.arccos(np.dot(first[:2] - target, second[:2] - target) / 45.0**2))
    assert abs(angle - 45.0) < 1.0
    cc.on_pose(_pose("heliv", second, 14.0))
    tasks = cc.on_pose(_pose("heliv", second, 25.0))  # still undecided: give it up
    assert cc.alarms[1].status == "unresolved" and cc.stage == "search"
    assert any(t.kind == "search" for t in tasks)
