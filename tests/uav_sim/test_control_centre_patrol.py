"""Continuous surveillance: patrol sweeps after the first, observation after the patrol, and
a mission with nothing confirmed ending when its patrol budget is spent."""

from __future__ import annotations

import numpy as np

from comets_core.messages import Event, Pose
from uav_sim.control_centre import ControlCentre, lawnmower
from uav_sim.control_config import ControlCentreConfig
from uav_sim.scenario import Area

AREA = Area(29, True, 0.0, 0.0, 0.0, 100.0, 0.0, 100.0)


def _centre(**kw) -> ControlCentre:
    return ControlCentre(
        AREA,
        lambda e, n: np.zeros_like(np.asarray(e, float)),
        {"marvin": "marvin", "heliv": "heliv"},
        ControlCentreConfig(**kw),
    )


def _pose(uav: str, p: np.ndarray, t: float) -> Pose:
    return Pose(t, uav, np.asarray(p, float), np.zeros(3), 0.0, 0.0, np.eye(8))


def _fly(cc: ControlCentre, t: float) -> float:
    """Fly the searcher along its whole current path, one waypoint per second."""
    for wp in cc.search_path:
        cc.on_pose(_pose("marvin", wp, t))
        t += 1.0
    return t


def _patrol_until_over(cc: ControlCentre, t: float) -> float:
    """Fly every patrol pass, waiting out the revisit period between them; the time after."""
    while cc.stage == "search" and t < 600:
        t = _fly(cc, t)
        if cc.stage == "search" and cc._next_pass_at is not None:
            t = max(t, cc._next_pass_at)
            cc.on_pose(_pose("marvin", cc.search_path[-1], t))
    return t


def _event(kind: str, alarm: int, pos, t: float) -> Event:
    return Event(t, kind, alarm, np.array([*pos, 0.0]), 0.5)


def test_no_patrol_budget_one_sweep_then_done() -> None:
    cc = _centre()
    cc.start(0.0)
    _fly(cc, 1.0)
    assert cc.stage == "done" and {t.kind for t in cc.tasks.values()} == {"idle"}
    assert cc.passes == 1


def test_patrol_sweeps_again_after_the_revisit_period_until_the_budget() -> None:
    cc = _centre(patrol_budget=100.0, revisit_period=40.0)
    cc.start(0.0)
    t = _fly(cc, 1.0)  # the first sweep takes ~ len(path) s < 40 s
    assert cc.stage == "search" and cc.passes == 1 and cc.sweep_done
    cc.on_pose(_pose("marvin", cc.search_path[-1], 39.0))
    assert cc.passes == 1  # waits for the revisit period
    cc.on_pose(_pose("marvin", cc.search_path[-1], 40.0))
    assert cc.passes == 2 and not cc.sweep_done and cc.tasks["marvin"].kind == "search"
    t = 40.0
    while cc.stage == "search" and t < 400:
        t = _fly(cc, t + 1.0)
        if cc.stage == "search" and cc._next_pass_at is not None:
            t = max(t, cc._next_pass_at)
            cc.on_pose(_pose("marvin", cc.search_path[-1], t))
    assert cc.stage == "done" and cc.passes == 3  # passes started at 0, 40 and 80 s
    assert any("patrol done" in m for _, m in cc.log)


def _legs(path: np.ndarray) -> list[float]:
    return np.unique(np.round(path[:, 0], 6)).tolist()


def test_every_other_patrol_pass_flies_between_the_previous_legs() -> None:
    """A weak fire between two legs is at the fan's far edge in one pass, so the next pass
    flies midway (patrol_stagger 0.5) and the one after on the first pass's legs again."""
    cc = _centre(patrol_budget=100.0, revisit_period=40.0)
    cc.start(0.0)
    legs = [_legs(cc.search_path)]
    t = 1.0
    while cc.stage == "search" and t < 400:
        t = _fly(cc, t)
        if cc.stage == "search" and cc._next_pass_at is not None:
            t = max(t, cc._next_pass_at)
            cc.on_pose(_pose("marvin", cc.search_path[-1], t))
            legs.append(_legs(cc.search_path))
    assert len(legs) == 3 and legs[0] == legs[2]
    half = cc.search_spacing / 2
    assert legs[1] == [e + half for e in legs[0] if e + half <= AREA.e_max]
    same = _centre(patrol_budget=100.0, revisit_period=40.0, patrol_stagger=0.0)
    same.start(0.0)
    t = _fly(same, 1.0)
    same.on_pose(_pose("marvin", same.search_path[-1], 40.0))
    assert _legs(same.search_path) == legs[0]


def test_a_fire_confirmed_on_patrol_is_observed_after_the_patrol() -> None:
    cc = _centre(patrol_budget=60.0, revisit_period=30.0)
    cc.start(0.0)
    cc.on_event(_event("detected", 1, (50, 50), 5.0))
    assert cc.stage == "confirmation"
    cc.on_event(_event("confirmed", 1, (50, 50), 10.0))
    assert cc.stage == "search"  # the patrol goes on: another fire may start
    _patrol_until_over(cc, 11.0)
    # passes start at 0 and 30 s; one at 60 s would be past the budget
    assert cc.stage == "observation" and cc.observing == 1 and cc.passes == 2


def test_two_fires_confirmed_on_patrol_are_each_orbited_by_one_observer() -> None:
    # without the observation round (paper §5.3): the second observer takes the other fire
    cc = _centre(patrol_budget=60.0, revisit_period=30.0, observe_dwell=0.0)
    cc.start(0.0)
    for aid, pos, t in ((1, (50, 50), 5.0), (2, (20, 80), 12.0)):
        cc.on_event(_event("detected", aid, pos, t))
        cc.on_event(_event("confirmed", aid, pos, t + 2.0))
    t = _patrol_until_over(cc, 15.0)
    assert cc.stage == "observation"
    orbits = {u: task for u, task in cc.tasks.items() if task.kind == "observe"}
    assert {task.alarm for task in orbits.values()} == {1, 2}
    for task in orbits.values():  # each on the observation circle of its own fire
        radii = np.linalg.norm(task.waypoints[:, :2] - task.target[:2], axis=1)
        np.testing.assert_allclose(radii, cc.observe_radius)
    # a relocated second fire moves its observer's orbit
    cc.on_event(_event("relocated", 2, (25, 80), t + 1.0))
    moved = next(task for task in cc.tasks.values() if task.alarm == 2)
    np.testing.assert_allclose(moved.target[:2], (25, 80))


def test_priority_areas_are_swept_first_in_every_pass() -> None:
    cc = _centre(priority_areas=((60.0, 100.0, 60.0, 100.0),))
    cc.start(0.0)
    path = cc.search_path
    sub = Area(29, True, 0.0, 0.0, 60.0, 100.0, 60.0, 100.0)
    first = lawnmower(sub, cc.search_spacing, cc.search_altitude, cc.ground_height)
    np.testing.assert_allclose(path[: len(first)], first)  # the priority rectangle first
    assert np.all(first[:, :2] >= 60.0)
    assert path[:, 0].min() < 30.0 and len(path) > len(first)  # then the whole area


def test_detection_after_done_is_still_confirmed() -> None:
    cc = _centre()
    cc.start(0.0)
    _fly(cc, 1.0)
    assert cc.stage == "done"
    tasks = cc.on_event(_event("detected", 4, (20, 20), 200.0))
    assert cc.stage == "confirmation" and any(t.kind == "goto_view" for t in tasks)


def test_the_observation_round_orbits_every_confirmed_fire_in_turn_nearest_next() -> None:
    cc = _centre(patrol_budget=60.0, revisit_period=30.0, observe_dwell=40.0)
    cc.start(0.0)
    fires = {1: (50, 50), 2: (20, 90), 3: (60, 20)}  # 3 is nearer 1 than 2 is
    for aid, t in ((1, 5.0), (2, 12.0), (3, 14.0)):
        cc.on_event(_event("detected", aid, fires[aid], t))
        cc.on_event(_event("confirmed", aid, fires[aid], t + 1.0))
    t = _patrol_until_over(cc, 16.0)
    assert cc.stage == "observation"

    def orbited() -> set[int | None]:
        return {task.alarm for task in cc.tasks.values() if task.kind == "observe"}

    order, t0 = [cc.observing], t
    assert orbited() == {cc.observing}  # both observers on the first fire
    while t < t0 + 200.0:
        t += 1.0
        cc.on_pose(_pose("heliv", np.array([*fires[cc.observing], 35.0]), t))
        if cc.observing != order[-1]:
            order.append(cc.observing)
            assert orbited() == {cc.observing}
    assert order == [1, 3, 2]
    # each move came 5 s (the lead) before the previous fire's 40 s were up
    assert [round(x) for x in np.diff(_starts(cc, order, t0))] == [35, 35]


def _starts(cc: ControlCentre, order: list[int], t0: float) -> list[float]:
    starts = {aid: t for t, msg in cc.log for aid in order if msg == f"observation of fire {aid}"}
    return [starts[a] for a in order]


def test_a_sweep_planned_before_the_searchers_first_pose_is_planned_again_from_it() -> None:
    cc = _centre()
    first = next(task for task in cc.start(0.0) if task.uav == "marvin")
    assert first.waypoints[0][0] < 50.0  # no pose yet: from the west side
    east = np.array([99.0, 1.0, 40.0])
    again = [task for task in cc.on_pose(_pose("marvin", east, 0.5)) if task.uav == "marvin"]
    assert again and again[0].kind == "search" and again[0].waypoints[0][0] > 50.0
    assert cc.on_pose(_pose("marvin", east, 1.0)) == []  # once only
