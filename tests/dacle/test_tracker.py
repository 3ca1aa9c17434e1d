"""The alarm tracker (§4.2) and each "What the equations hide" point (docs/dacle.md)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from dacle import probability as prob
from dacle.grid import GridAlarm
from dacle.scenario import IR_PD, IR_PF, look_at_view
from dacle.tracker import AlarmTracker, TrackerConfig

FIRE = np.array([100.0, 100.0, 0.0])
C_M = np.diag([4.0, 4.0, 1.0])


def orbit_view(t, angle, seq=0, target=FIRE, cam="ir", pd=IR_PD, pf=IR_PF):
    pos = target + np.array([40 * math.cos(angle), 40 * math.sin(angle), 30.0])
    return look_at_view(t, "heliv", cam, pos, target, frame_seq=seq, pd=pd, pf=pf)


def frame(tr: AlarmTracker, t: float, xs, view=None, pd=IR_PD, pf=IR_PF, uav="heliv", cam="ir"):
    xs = np.asarray(xs, dtype=float).reshape(-1, 3)
    return tr.process_frame(t, uav, cam, pd, pf, xs, np.repeat(C_M[None], len(xs), 0), view)


def test_new_image_alarm_starts_at_eq3() -> None:
    tr = AlarmTracker()
    events, _ = frame(tr, 0.0, [FIRE], pd=0.892, pf=0.031)
    (track,) = tr.tracks.values()
    assert track.p == pytest.approx(prob.initial_probability(0.892, 0.031), abs=1e-12)
    assert [e.type for e in events] == ["detected"]
    np.testing.assert_allclose(track.position, FIRE)
    np.testing.assert_allclose(track.cov, C_M)


def test_paper_exact_mode_reproduces_eq11_and_eq12_sequence() -> None:
    cfg = replace(TrackerConfig.paper(), eps=1e-6, confirm=0.999999)
    tr = AlarmTracker(cfg)
    pd, pf = 0.8, 0.1
    frame(tr, 0.0, [FIRE], orbit_view(0.0, 0.0, 0, pd=pd, pf=pf), pd, pf)
    frame(tr, 1.0, [FIRE + 0.5], orbit_view(1.0, 0.01, 1, pd=pd, pf=pf), pd, pf)
    frame(tr, 2.0, [], orbit_view(2.0, 0.02, 2, pd=pd, pf=pf), pd, pf)  # a miss: eq. 12
    (track,) = tr.tracks.values()
    p = prob.initial_probability(pd, pf)
    p = prob.update_detected(p, [pd], [pf])
    p = prob.update_missed(p, pd, pf)
    assert track.p == pytest.approx(p, abs=1e-12)
    # position: eqs. 9-10 of the two measures
    np.testing.assert_allclose(track.cov, C_M / 2, atol=1e-12)
    np.testing.assert_allclose(track.position, FIRE + 0.25, atol=1e-12)


def test_ir_pd_one_neither_confirms_on_first_frame_nor_zeroes_on_a_miss() -> None:
    tr = AlarmTracker()
    events, _ = frame(tr, 0.0, [FIRE], orbit_view(0.0, 0.0))
    (track,) = tr.tracks.values()
    assert track.p > 0.9  # eq. 3 with the clamped P_D = 0.99: 0.9175
    assert track.status == "tentative" and "confirmed" not in [e.type for e in events]
    # a miss from a new viewpoint lowers p but does not make it exactly 0
    frame(tr, 5.0, [], orbit_view(5.0, math.radians(40), 1))
    assert 0.0 < track.p < 0.9


def test_independent_viewpoints_confirm_a_real_fire() -> None:
    """A lone vehicle's viewpoints are witnesses, whatever the unit; with witness_unit="vehicle"
    (the default) and another vehicle in the fleet, a second vehicle is needed."""
    cases = (("viewpoint", True), ("look", True), ("vehicle", False), ("vehicle", True))
    for unit, others in cases:
        tr = AlarmTracker(TrackerConfig(witness_unit=unit))
        if others:  # Karma streams too, looking elsewhere
            frame(tr, 0.0, [], None, uav="karma", cam="left")
        rng = np.random.default_rng(0)
        types = []
        for k, a in enumerate(np.linspace(0.0, math.radians(60), 12)):
            ev, _ = frame(tr, float(k), [FIRE + rng.normal(size=3)], orbit_view(float(k), a, k))
            types += [e.type for e in ev]
        active = [t for t in tr.tracks.values() if t.active]
        assert len(active) == 1 and active[0].p > 0.9
        if unit != "vehicle" or not others:
            assert active[0].status == "confirmed" and types.count("confirmed") == 1
            continue
        assert active[0].status == "tentative" and active[0].witnesses(fleet=tr.fleet()) == 1
        frame(tr, 12.0, [FIRE], orbit_view(12.0, 0.0, 12, cam="visual"), cam="visual")  # same UAV
        assert active[0].status == "tentative"
        ev, _ = frame(tr, 13.0, [FIRE + 0.3], None, uav="karma", cam="left")  # another one
        assert active[0].status == "confirmed" and "confirmed" in [e.type for e in ev]


def test_two_cameras_of_one_vehicle_from_one_viewpoint_are_one_witness() -> None:
    """The fast-turn ghost: Heliv's IR and visual frames of one moment share its pose error."""
    tr = AlarmTracker()
    for k in range(3):
        frame(tr, float(k), [FIRE], orbit_view(float(k), 0.01 * k, k))
        view = orbit_view(float(k), 0.01 * k, k, cam="visual")
        frame(tr, float(k) + 0.5, [FIRE + 0.2], view, cam="visual")
    (track,) = [t for t in tr.tracks.values() if t.active]
    assert track.p > 0.9 and len(track.looks) == 2  # two cameras, each with a positive look
    assert track.witnesses() == 1 and track.status == "tentative"
    # the same vehicle from 40° round: another navigation error, a second witness once both
    # of its cameras saw the fire from there (infrared alone is not: a sun-heated rock)
    frame(tr, 5.0, [FIRE + 0.1], orbit_view(5.0, math.radians(40), 5))
    assert track.witnesses(tr.cameras(5.0), tr.fleet()) == 1 and track.status == "tentative"
    view = orbit_view(5.5, math.radians(40), 6, cam="visual")
    frame(tr, 5.5, [FIRE + 0.2], view, cam="visual")
    assert track.witnesses(tr.cameras(5.5), tr.fleet()) == 2 and track.status == "confirmed"


def test_persistent_distractor_seen_by_one_camera_is_not_confirmed() -> None:
    """Thirty frames of one sun-heated roof from one hovering camera: one witness, not 30."""
    rng = np.random.default_rng(1)
    roof = np.array([50.0, 60.0, 8.0])

    def run(cfg: TrackerConfig) -> AlarmTracker:
        tr = AlarmTracker(cfg)
        for k in range(30):
            v = orbit_view(float(k), 1.0 + 0.002 * k, k, target=roof)  # hovering: tiny drift
            frame(tr, float(k), [roof + rng.normal(size=3) * 0.5], v)
        return tr

    tr = run(TrackerConfig())
    (track,) = [t for t in tr.tracks.values() if t.active]
    assert track.status == "tentative"
    assert track.witnesses() == 1 and len(track.looks["heliv/ir"]) == 1
    # the paper's independence assumption (every frame a witness) would confirm it
    paper = run(TrackerConfig(look_min_angle=0.0, min_witnesses=1))
    assert any(t.status == "confirmed" for t in paper.tracks.values())


def test_second_camera_is_an_independent_witness() -> None:
    tr = AlarmTracker()
    frame(tr, 0.0, [FIRE], orbit_view(0.0, 0.0))
    ev, _ = frame(tr, 1.0, [FIRE + 0.3], None, pd=0.892, pf=0.031, uav="karma", cam="visual")
    (track,) = [t for t in tr.tracks.values() if t.active]
    assert track.status == "confirmed" and "confirmed" in [e.type for e in ev]


def test_duplicates_from_the_3d_gate_are_merged() -> None:
    """χ²₃(9) rejects ~2.9 % of correct associations: without merging one fire becomes many."""
    rng = np.random.default_rng(2)
    noise = rng.multivariate_normal(np.zeros(3), C_M, size=400)

    def run(cfg: TrackerConfig) -> AlarmTracker:
        tr = AlarmTracker(cfg)
        for k, e in enumerate(noise):
            frame(tr, float(k), [FIRE + e], orbit_view(float(k), 0.01 * k, k))
        return tr

    no_merge = run(TrackerConfig(merge_gate=0.0))
    assert sum(t.n_measures == 1 for t in no_merge.tracks.values()) >= 2  # duplicates were born
    merged = run(TrackerConfig())
    active = [t for t in merged.tracks.values() if t.active]
    assert len(active) == 1 and active[0].n_measures == 400  # every measure in one alarm
    assert merged.counts["merged"] > 0
    gone = [t for t in merged.tracks.values() if t.status == "merged"]
    assert len(gone) == merged.counts["merged"]
    assert all(t.merged_into is not None and t.merged_into in merged.tracks for t in gone)
    published = {a.id: a for a in merged.alarms()}
    for t in gone:  # a merged alarm says where it went, it is no "discarded" at a high p
        if t.id in published:
            assert published[t.id].status == "merged"
            assert published[t.id].merged_into == t.merged_into
    # one look per 10° of viewpoint, each worth one measure (correlated frames, see docs), and
    # a fraction rho of the error shared by all looks of the UAV
    n_looks = len(active[0].looks["heliv/ir"])
    assert 15 < n_looks < 30
    rho = TrackerConfig().shared_error
    np.testing.assert_allclose(active[0].cov, rho * C_M + (1 - rho) * C_M / n_looks, rtol=1e-9)
    # the paper's eqs. 9-10 (every frame independent): all 400 measures' information
    paper = run(TrackerConfig(look_min_angle=0.0, shared_error=0.0))
    (one,) = [t for t in paper.tracks.values() if t.active]
    assert one.n_measures == 400
    np.testing.assert_allclose(one.cov, C_M / 400, rtol=1e-9)


def test_merge_keeps_distinct_fires_apart() -> None:
    tr = AlarmTracker()
    other = FIRE + np.array([30.0, 0.0, 0.0])
    for k in range(5):
        frame(tr, float(k), [FIRE, other], orbit_view(float(k), 0.2 * k, k))
    assert len([t for t in tr.tracks.values() if t.active]) == 2


def test_nearest_per_uav_suppresses_fragments_of_one_fire() -> None:
    tr = AlarmTracker()
    frame(tr, 0.0, [FIRE], orbit_view(0.0, 0.0))
    frame(tr, 1.0, [FIRE + 0.2, FIRE + np.array([2.5, 0.0, 0.0])], orbit_view(1.0, 0.0, 1))
    (track,) = tr.tracks.values()
    assert track.n_measures == 2 and tr.counts["suppressed"] == 1


def test_grid_alarm_alone_cannot_confirm_and_grid_updates_replace() -> None:
    tr = AlarmTracker()
    ga = GridAlarm(7, 0.0, FIRE.copy(), np.diag([25.0, 25.0, 1.0]), 0.95, 40)
    ev = tr.update_grid(0.0, [ga])
    assert [e.type for e in ev] == ["detected"]
    (track,) = tr.tracks.values()
    for k in range(20):  # the same region re-extracted: replaced, not fused twenty times
        tr.update_grid(float(k), [GridAlarm(7, float(k), FIRE.copy(), ga.cov, 0.95, 40)])
    assert track.status == "tentative" and track.p == pytest.approx(0.95)
    np.testing.assert_allclose(track.cov, ga.cov)
    # an infrared look at it now confirms it (two independent witnesses)
    ev, _ = frame(tr, 30.0, [FIRE + 1.0], orbit_view(30.0, 0.0))
    assert track.status == "confirmed"
    assert track.p == pytest.approx(
        prob.combine_independent(0.95, prob.initial_probability(0.99, IR_PF)), abs=1e-12
    )


def test_a_red_truck_one_camera_saw_is_not_confirmed_before_the_other_camera_looks() -> None:
    """Evaluation seed 9090 run 4: a red truck with a hot engine raised a fire-sensor alarm,
    Heliv's visual camera (the wider one) saw red at the edge of its frame, and that one
    frame plus the grid confirmed it before the infrared camera had it in view. A viewpoint
    of a vehicle witnesses only once each of its cameras saw the alarm from there."""
    tr = AlarmTracker()
    tr.update_grid(0.0, [GridAlarm(7, 0.0, FIRE.copy(), np.diag([25.0, 25.0, 1.0]), 0.92, 40)])
    (track,) = tr.tracks.values()
    frame(tr, 1.0, [], None)  # Heliv's IR streams, the alarm not in its view yet
    frame(tr, 1.0, [FIRE + 0.5], orbit_view(1.0, 0.0, 1, cam="visual"), 0.95, 0.01, cam="visual")
    assert track.p > 0.99 and track.status == "tentative"
    assert track.witnesses() == 2 and track.witnesses(tr.cameras(1.0)) == 1
    # the infrared camera looks from the same side and sees nothing hot: no confirmation
    frame(tr, 1.5, [], orbit_view(1.5, 0.01, 2))
    assert track.status != "confirmed"
    # a real fire: the infrared camera sees it too, and the vehicle is a witness
    fire = AlarmTracker()
    fire.update_grid(0.0, [GridAlarm(7, 0.0, FIRE.copy(), np.diag([25.0, 25.0, 1.0]), 0.92, 40)])
    frame(fire, 1.0, [], None)
    frame(fire, 1.0, [FIRE], orbit_view(1.0, 0.0, 1, cam="visual"), 0.95, 0.01, cam="visual")
    frame(fire, 1.5, [FIRE + 0.3], orbit_view(1.5, 0.01, 2))
    (real,) = fire.tracks.values()
    assert real.status == "confirmed"
    # a camera that stopped streaming camera_stale s ago is no longer asked
    assert fire.cameras(1.5 + fire.config.camera_stale + 1.0) == {"heliv": set()}


def test_grid_alarm_fading_lowers_the_track() -> None:
    tr = AlarmTracker()
    tr.update_grid(0.0, [GridAlarm(3, 0.0, FIRE.copy(), np.eye(3) * 9, 0.8, 10)])
    ev = tr.update_grid(1.0, [], stale_p={3: 0.1})
    (track,) = tr.tracks.values()
    assert track.status == "discarded" and [e.type for e in ev] == ["discarded"]


def test_occluded_alarm_gets_no_negative_information() -> None:
    from comets_core.dem import DEM

    h = np.zeros((41, 41))
    h[:, 10:12] = 200.0  # a high wall at E = 50..55 m between camera and alarm
    dem = DEM(h, (0.0, 0.0), 5.0)
    tr = AlarmTracker(dem=dem)
    tr.update_grid(0.0, [GridAlarm(1, 0.0, FIRE.copy(), np.eye(3) * 9, 0.8, 10)])
    (track,) = tr.tracks.values()
    v = look_at_view(1.0, "heliv", "ir", np.array([10.0, 100.0, 60.0]), FIRE)
    frame(tr, 1.0, [], v)
    assert track.p == pytest.approx(0.8)  # hidden: eq. 12 not applied
    v2 = look_at_view(2.0, "heliv", "ir", np.array([130.0, 100.0, 30.0]), FIRE)
    frame(tr, 2.0, [], v2)
    assert track.p < 0.2 and track.status == "discarded"


def test_late_view_applies_eq12_to_the_others_only() -> None:
    tr = AlarmTracker(TrackerConfig(geometric_pd=False))
    tr.update_grid(0.0, [GridAlarm(1, 0.0, FIRE.copy(), np.eye(3) * 9, 0.8, 10)])
    other = FIRE + np.array([0.0, 20.0, 0.0])
    tr.update_grid(
        0.0,
        [
            GridAlarm(1, 0.0, FIRE.copy(), np.eye(3) * 9, 0.8, 10),
            GridAlarm(2, 0.0, other, np.eye(3) * 9, 0.8, 10),
        ],
    )
    _, associated = frame(tr, 1.0, [FIRE], None)
    v = look_at_view(1.0, "heliv", "ir", FIRE + np.array([80.0, 0.0, 50.0]), FIRE)
    tr.apply_view(v, associated)
    p = {t.grid.grid_id: t.p for t in tr.tracks.values()}
    assert p[1] > 0.9 and p[2] < 0.2


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="discard"):
        TrackerConfig(discard=0.95)
    with pytest.raises(ValueError, match="eps"):
        TrackerConfig(eps=0.0)


def test_grid_region_split_next_to_a_discarded_alarm_raises_nothing() -> None:
    tr = AlarmTracker(TrackerConfig(geometric_pd=False))
    big = np.diag([100.0, 100.0, 1.0])
    tr.update_grid(0.0, [GridAlarm(1, 0.0, FIRE.copy(), big, 0.85, 60)])
    (track,) = tr.tracks.values()
    frame(tr, 1.0, [], orbit_view(1.0, 0.0))  # a camera sees nothing there: discarded
    assert track.status == "discarded"
    # the hot region splits: id 1 keeps the larger part, id 2 is new, both near the alarm
    ev = tr.update_grid(
        2.0,
        [
            GridAlarm(1, 2.0, FIRE + [3.0, 0, 0], big, 0.85, 40),
            GridAlarm(2, 2.0, FIRE - [8.0, 0, 0], big, 0.8, 20),
        ],
    )
    assert ev == [] and len(tr.tracks) == 1
    # once the grid has cleared the region, a region forming there again is a new alarm
    tr.update_grid(3.0, [])
    ev = tr.update_grid(4.0, [GridAlarm(3, 4.0, FIRE.copy(), big, 0.9, 50)])
    assert [e.type for e in ev] == ["detected"] and len(tr.tracks) == 2


def test_split_region_of_an_active_alarm_stays_one_alarm() -> None:
    tr = AlarmTracker()
    big = np.diag([100.0, 100.0, 1.0])
    tr.update_grid(0.0, [GridAlarm(1, 0.0, FIRE.copy(), big, 0.85, 60)])
    ev = tr.update_grid(
        1.0,
        [
            GridAlarm(1, 1.0, FIRE + [2.0, 0, 0], big, 0.85, 20),
            GridAlarm(2, 1.0, FIRE - [6.0, 0, 0], big, 0.8, 35),
        ],
    )
    (track,) = tr.tracks.values()
    assert ev == [] or all(e.type == "relocated" for e in ev)
    assert track.grid.grid_id == 2  # the larger region now represents the alarm


def test_shared_navigation_error_keeps_the_covariance_honest() -> None:
    """A UAV's navigation bias is common to all its looks: NEES ~ 3 with the model, not without."""
    rng = np.random.default_rng(5)
    rho = 0.3
    nees = {0.0: [], rho: []}
    views = [orbit_view(float(k), math.radians(11.0 * k), k) for k in range(30)]
    for _ in range(25):
        bias = rng.multivariate_normal(np.zeros(3), rho * C_M)
        noise = rng.multivariate_normal(np.zeros(3), (1 - rho) * C_M, size=30)
        for shared in nees:
            tr = AlarmTracker(TrackerConfig(shared_error=shared))
            for k in range(30):  # 30 viewpoints 11° apart: 30 looks
                frame(tr, float(k), [FIRE + bias + noise[k]], views[k])
            (track,) = [t for t in tr.tracks.values() if t.active]
            e = track.position - FIRE
            nees[shared].append(float(e @ np.linalg.solve(track.cov, e)))
    assert 1.5 < np.mean(nees[rho]) < 5.0  # χ²₃ has mean 3
    assert np.mean(nees[0.0]) > 10.0  # ignoring the shared error: over-confident


def test_two_new_grid_alarms_of_one_extraction_are_two_tracks() -> None:
    """Regression: the second new grid alarm of a call was gated against the first one's
    just-created track, still at the placeholder (0, 0, 0) with an identity covariance."""
    tr = AlarmTracker()
    cov = np.diag([25.0, 25.0, 1.0])
    events = tr.update_grid(
        10.0,
        [
            GridAlarm(1, 10.0, np.array([100.0, 80.0, 0.0]), cov, 0.8, 30),
            GridAlarm(2, 10.0, np.array([3.0, -2.0, 0.0]), cov, 0.8, 30),
        ],
    )
    assert len(tr.tracks) == 2
    assert [e.type for e in events] == ["detected", "detected"]
    positions = sorted(tuple(t.position[:2]) for t in tr.tracks.values())
    np.testing.assert_allclose(positions, [(3.0, -2.0), (100.0, 80.0)])
    # and two new regions of one extraction close together stay two alarms (the grid
    # separates its regions; a split keeps the old id on the larger part)
    tr = AlarmTracker()
    tr.update_grid(
        0.0,
        [
            GridAlarm(1, 0.0, FIRE.copy(), cov, 0.8, 30),
            GridAlarm(2, 0.0, FIRE + [6.0, 0.0, 0.0], cov, 0.8, 30),
        ],
    )
    assert len(tr.tracks) == 2


def test_merged_alarm_message_round_trip() -> None:
    from comets_core.messages import Alarm, MessageError

    a = Alarm(3, 1.0, FIRE.copy(), C_M.copy(), 0.9, "merged", ("heliv/ir",), 2, merged_into=1)
    back = Alarm.from_dict(a.to_dict())
    assert (back.status, back.merged_into) == ("merged", 1)
    bad = a.to_dict() | {"merged_into": None}
    with pytest.raises(MessageError, match="merged_into"):
        Alarm.from_dict(bad)


def test_a_confirmation_needs_a_located_alarm() -> None:
    """Two vehicles agree on a fire, but with σ = 5 m: confirming it would put a "fire" up to
    10 m from where it is (a transient false confirmation); it waits for better measures."""
    tr = AlarmTracker()
    wide = np.diag([25.0, 25.0, 1.0])
    tr.process_frame(0.0, "heliv", "ir", IR_PD, IR_PF, FIRE[None], wide[None], None)
    tr.process_frame(1.0, "marvin", "photo", 0.9, 0.03, FIRE[None], wide[None], None)
    (track,) = tr.tracks.values()
    assert track.p > 0.9 and track.witnesses() == 2 and track.status == "tentative"
    ev, _ = frame(tr, 2.0, [FIRE + 0.2], None, uav="karma", cam="left")  # σ 2 m: now located
    assert track.status == "confirmed" and "confirmed" in [e.type for e in ev]
    assert TrackerConfig.paper().confirm_max_std > 1e6  # the paper confirms on p alone


def test_look_min_interval_joins_fast_viewpoint_changes() -> None:
    for interval, n_looks in ((0.0, 6), (10.0, 2)):
        tr = AlarmTracker(TrackerConfig(look_min_interval=interval))
        for k in range(6):  # 15° further round every 2 s
            frame(tr, 2.0 * k, [FIRE], orbit_view(2.0 * k, math.radians(15.0 * k), k))
        (track,) = tr.tracks.values()
        assert len(track.looks["heliv/ir"]) == n_looks
