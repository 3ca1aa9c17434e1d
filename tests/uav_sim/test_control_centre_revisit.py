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


def _confirming(**config) -> ControlCentre:
    area = Area(29, True, 0.0, 0.0, 0.0, 200.0, 0.0, 200.0)
    cc = ControlCentre(
        area,
        lambda e, n: np.zeros_like(np.asarray(e, float)),
        {"marvin": "marvin", "heliv": "heliv"},
        ControlCentreConfig(revisit_after=10.0, max_looks=2, **config),
    )
    cc.start(0.0)
    cc.on_event(Event(1.0, "detected", 1, np.array([100.0, 100.0, 0.0]), 0.8))
    return cc


def _dwell(cc: ControlCentre, t: float, p: float | None = None) -> list:
    """Heliv arrives at its viewpoint at ``t`` and dwells 11 s there; DACLE's alarm record
    says ``p`` meanwhile (None: no record)."""
    view = cc.tasks["heliv"].waypoints[-1]
    assert cc.on_pose(_pose("heliv", view, t)) == []
    if p is not None:
        cc.on_alarm(1, p)
    return cc.on_pose(_pose("heliv", view, t + 11.0))


def test_a_viewpoint_that_moves_p_is_progress_and_the_confirmer_goes_on() -> None:
    """Negative information coming in slowly (p 0.8 -> 0.6 -> 0.4 ...): no give-up after
    max_looks viewpoints; a viewpoint that changes nothing counts as before."""
    cc = _confirming()
    t, p = 2.0, 0.8
    for _ in range(5):  # five viewpoints, each lowering p by 0.1: more than max_looks = 2
        p -= 0.1
        tasks = _dwell(cc, t, p)
        assert cc.alarms[1].status == "tentative" and tasks[0].kind == "goto_view"
        t += 20.0
    tasks = _dwell(cc, t)  # p did not move: the first stale viewpoint
    assert cc.alarms[1].status == "tentative" and tasks[0].kind == "goto_view"
    _dwell(cc, t + 20.0, p + 0.01)  # less than look_progress: the second, max_looks
    assert cc.alarms[1].status == "unresolved" and cc.stage == "search"


def test_max_viewpoints_bounds_the_looks_even_with_progress() -> None:
    cc = _confirming(max_viewpoints=3)
    t, p = 2.0, 0.8
    for k in range(3):
        p -= 0.1
        _dwell(cc, t, p)
        t += 20.0
        assert (cc.alarms[1].status == "unresolved") == (k == 2)
