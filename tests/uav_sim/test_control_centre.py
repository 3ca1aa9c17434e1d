from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from comets_core.messages import Event, Pose, Task
from uav_sim.control_centre import ControlCentre, lawnmower
from uav_sim.control_config import ControlCentreConfig
from uav_sim.scenario import Area

AREA = Area(29, True, 0.0, 0.0, -100.0, 100.0, -150.0, 150.0)


def ground(e, n):
    return 100.0 + 0.0 * np.asarray(e)


def _pose(uav, pos):
    return Pose(
        t=0.0,
        uav=uav,
        position=np.asarray(pos, float),
        attitude=np.zeros(3),
        pan=0.0,
        tilt=0.0,
        cov=np.eye(8),
    )


def _cc(**config):
    cc = ControlCentre(
        AREA,
        ground,
        {"marvin": "marvin", "heliv": "heliv", "karma": "karma"},
        ControlCentreConfig(search_spacing=40.0, **config),
    )
    cc.on_pose(_pose("marvin", [-90, -140, 110]))
    cc.on_pose(_pose("heliv", [-95, -140, 110]))
    cc.on_pose(_pose("karma", [-99, -140, 130]))
    return cc


def _by_uav(tasks):
    return {t.uav: t for t in tasks}


def _event(kind, alarm, pos, t=10.0):
    return Event(t=t, type=kind, alarm=alarm, position=np.asarray(pos, float), p=0.8)


def test_lawnmower_covers_area_with_legs_at_spacing():
    path = lawnmower(AREA, 40.0, 30.0, ground, start=np.array([-90.0, -140.0]))
    assert np.allclose(path[:, 2], 130.0)
    legs = np.unique(path[:, 0])
    assert np.allclose(np.diff(legs), 40.0) and legs.min() == -80.0 and legs.max() == 80.0
    assert path[0, 0] == -80.0 and path[0, 1] < 0  # starts at the corner nearest the start
    assert path[:, 1].min() == -130.0 and path[:, 1].max() == 130.0


def test_search_then_confirmation_then_resume():
    cc = _cc()
    tasks = _by_uav(cc.start(0.0))
    assert tasks["marvin"].kind == "search" and tasks["heliv"].kind == "idle"
    full = len(tasks["marvin"].waypoints)
    # Marvin progresses along its path.
    for wp in tasks["marvin"].waypoints[:5]:
        cc.on_pose(_pose("marvin", wp))
    alarm = np.array([20.0, 10.0, 100.0])
    tasks = _by_uav(cc.on_event(_event("detected", 1, alarm)))
    assert cc.stage == "confirmation"
    hold, view = tasks["marvin"], tasks["heliv"]
    assert hold.kind == "hold" and view.kind == "goto_view"
    assert np.allclose(hold.target, alarm) and view.alarm == 1
    assert np.hypot(*(hold.waypoints[0, :2] - alarm[:2])) == pytest.approx(cc.safe_distance)
    assert np.hypot(*(view.waypoints[0, :2] - alarm[:2])) == pytest.approx(cc.view_distance)
    # A second alarm queues; discarding the first sends Heliv to the second.
    assert cc.on_event(_event("detected", 2, [-50.0, 80.0, 100.0])) == []
    tasks = _by_uav(cc.on_event(_event("discarded", 1, alarm)))
    assert tasks["heliv"].alarm == 2 and cc.stage == "confirmation"
    tasks = _by_uav(cc.on_event(_event("discarded", 2, [-50.0, 80.0, 100.0])))
    assert cc.stage == "search" and tasks["marvin"].kind == "search"
    assert len(tasks["marvin"].waypoints) == full - 5  # resumes where it stopped


def test_confirmed_fire_starts_observation_120_degrees_apart():
    cc = _cc()
    cc.start(0.0)
    fire = np.array([10.0, -20.0, 100.0])
    cc.on_event(_event("detected", 3, fire))
    tasks = _by_uav(cc.on_event(_event("confirmed", 3, fire)))
    assert cc.stage == "observation"
    m, h, k = tasks["marvin"], tasks["heliv"], tasks["karma"]
    assert m.kind == h.kind == "observe" and k.kind == "overview"
    a = m.waypoints[0, :2] - fire[:2]
    b = h.waypoints[0, :2] - fire[:2]
    ang = math.degrees(math.acos(a @ b / np.linalg.norm(a) / np.linalg.norm(b)))
    assert ang == pytest.approx(120.0, abs=1e-6)
    assert np.allclose(m.target, fire) and len(k.waypoints) >= 4
    # each observer orbits the fire on the observation circle, both the same way round
    for task in (m, h):
        assert len(task.waypoints) == ControlCentreConfig().observe_orbit_points
        radii = np.linalg.norm(task.waypoints[:, :2] - fire[:2], axis=1)
        assert np.allclose(radii, ControlCentreConfig().observe_radius)
        rel = task.waypoints[:, :2] - fire[:2]
        nxt = np.roll(rel, -1, axis=0)
        assert np.all(rel[:, 0] * nxt[:, 1] - rel[:, 1] * nxt[:, 0] > 0)  # counter-clockwise


def test_one_orbit_point_is_a_hover():
    cc = _cc(observe_orbit_points=1)
    cc.start(0.0)
    fire = np.array([10.0, -20.0, 100.0])
    cc.on_event(_event("detected", 3, fire))
    tasks = _by_uav(cc.on_event(_event("confirmed", 3, fire)))
    assert len(tasks["marvin"].waypoints) == len(tasks["heliv"].waypoints) == 1


def test_vehicle_leaving_is_replanned_around():
    cc = _cc()
    cc.start(0.0)
    # Marvin leaves during the search: Heliv takes the search path.
    tasks = _by_uav(cc.on_vehicle("leave", "marvin", 5.0))
    assert tasks["heliv"].kind == "search" and "marvin" not in tasks
    # Marvin comes back: it is the preferred searcher again.
    tasks = _by_uav(cc.on_vehicle("join", "marvin", 6.0))
    assert tasks["marvin"].kind == "search" and tasks["heliv"].kind == "idle"
    # Heliv leaves during confirmation: Marvin confirms with its own camera.
    cc.on_event(_event("detected", 1, [0.0, 0.0, 100.0]))
    tasks = _by_uav(cc.on_vehicle("leave", "heliv", 7.0))
    assert tasks["marvin"].kind == "goto_view"
    assert cc.on_vehicle("leave", "heliv", 8.0) == []


def test_unknown_inputs_raise():
    with pytest.raises(ValueError, match="unknown type"):
        ControlCentre(AREA, ground, {"x": "boat"})
    cc = _cc()
    with pytest.raises(ValueError, match="liveliness"):
        cc.on_vehicle("vanish", "marvin", 0.0)


def test_alarm_raised_again_where_one_was_just_discarded_is_ignored():
    cc = _cc()
    cc.start(0.0)
    cc.on_event(_event("detected", 1, [20.0, 10.0, 100.0], t=10.0))
    cc.on_event(_event("discarded", 1, [20.0, 10.0, 100.0], t=20.0))
    assert cc.stage == "search"
    assert cc.on_event(_event("detected", 2, [25.0, 12.0, 100.0], t=25.0)) == []
    assert cc.stage == "search" and cc.alarms[2].status == "ignored"
    # Elsewhere, or much later, a new alarm is confirmed as usual.
    tasks = _by_uav(cc.on_event(_event("detected", 3, [-60.0, 90.0, 100.0], t=30.0)))
    assert cc.stage == "confirmation" and tasks["heliv"].alarm == 3
    cc.on_event(_event("discarded", 3, [-60.0, 90.0, 100.0], t=40.0))
    tasks = _by_uav(cc.on_event(_event("detected", 4, [22.0, 10.0, 100.0], t=400.0)))
    assert tasks["heliv"].alarm == 4
    # A later "confirmed" of an ignored alarm still starts the observation.
    tasks = _by_uav(cc.on_event(_event("confirmed", 2, [25.0, 12.0, 100.0], t=401.0)))
    assert cc.stage == "observation"


_STEP = st.one_of(
    st.tuples(
        st.sampled_from(["detected", "discarded", "confirmed", "relocated"]),
        st.integers(1, 5),
        st.floats(-90, 90),
        st.floats(-140, 140),
    ),
    st.tuples(st.sampled_from(["leave", "join"]), st.sampled_from(["marvin", "heliv", "karma"])),
)


@settings(max_examples=60, deadline=None)
@given(st.lists(_STEP, max_size=25))
def test_any_event_sequence_gives_valid_tasks_for_present_vehicles(steps):
    cc = _cc()
    cc.start(0.0)
    for k, step in enumerate(steps):
        t = 1.0 + k
        if step[0] in ("leave", "join"):
            tasks = cc.on_vehicle(step[0], step[1], t)
        else:
            kind, aid, e, n = step
            tasks = cc.on_event(_event(kind, aid, [e, n, 100.0], t=t))
        assert cc.stage in ("search", "confirmation", "observation")
        for task in tasks:
            assert task.uav in cc.present
            assert Task.from_dict(task.to_dict()).kind == task.kind
            if task.kind in ("hold", "goto_view"):
                assert task.target is not None and len(task.waypoints) == 1
            if task.kind == "observe":  # an orbit round the target
                assert task.target is not None and len(task.waypoints) >= 1


def test_sweep_first_queues_alarms_until_the_lawnmower_ends():
    cc = ControlCentre(
        AREA,
        ground,
        {"marvin": "marvin", "heliv": "heliv"},
        ControlCentreConfig(search_spacing=40.0, sweep_first=True),
    )
    cc.on_pose(_pose("marvin", [-90, -140, 110]))
    path = _by_uav(cc.start(0.0))["marvin"].waypoints
    assert cc.on_event(_event("detected", 1, [20.0, 10.0, 100.0])) == []
    assert cc.on_event(_event("detected", 2, [-60.0, 90.0, 100.0])) == []
    assert cc.stage == "search"
    tasks = []
    for wp in path:
        tasks += cc.on_pose(_pose("marvin", wp))
    assert cc.stage == "confirmation" and cc.sweep_done
    kinds = {t.uav: t.kind for t in tasks}
    assert kinds == {"marvin": "hold", "heliv": "goto_view"}
