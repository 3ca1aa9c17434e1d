"""sweep_first: a fire confirmed during the sweep waits for the sweep and the other alarms."""

from __future__ import annotations

import numpy as np

from comets_core.messages import Event, Pose
from uav_sim.control_centre import ControlCentre
from uav_sim.control_config import ControlCentreConfig
from uav_sim.scenario import Area


def _centre() -> ControlCentre:
    area = Area(29, True, 0.0, 0.0, 0.0, 100.0, 0.0, 100.0)
    return ControlCentre(
        area,
        lambda e, n: np.zeros_like(np.asarray(e, float)),
        {"marvin": "marvin", "heliv": "heliv"},
        ControlCentreConfig(sweep_first=True),
    )


def _pose(uav: str, p: np.ndarray, t: float) -> Pose:
    return Pose(t, uav, np.asarray(p, float), np.zeros(3), 0.0, 0.0, np.eye(8))


def _event(kind: str, alarm: int, pos: tuple[float, float], t: float) -> Event:
    return Event(t, kind, alarm, np.array([*pos, 0.0]), 0.5)


def test_confirmed_during_sweep_waits_for_the_other_alarms() -> None:
    cc = _centre()
    cc.start(0.0)
    assert cc.stage == "search"
    cc.on_event(_event("detected", 1, (20, 20), 1.0))
    cc.on_event(_event("detected", 2, (80, 80), 2.0))
    assert cc.on_event(_event("confirmed", 2, (80, 80), 3.0)) == []
    assert cc.stage == "search"  # the sweep goes on
    path = cc.search_path
    for k, wp in enumerate(path):  # fly the whole sweep
        tasks = cc.on_pose(_pose("marvin", wp, 4.0 + k))
    assert cc.stage == "confirmation" and cc.confirming == 1  # the pending alarm first
    assert any(t.kind == "goto_view" and t.uav == "heliv" for t in tasks)
    tasks = cc.on_event(_event("discarded", 1, (20, 20), 100.0))
    assert cc.stage == "observation" and cc.observing == 2
    assert {t.kind for t in tasks} == {"observe"}
