"""Eq. 12's P_D from the look's geometry, the detector's P_D against pixels on target, and the
paper's equations one switch away (``TrackerConfig.paper()``) on one recorded sequence."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aiip.pixels_on_target import fit_logistic, object_sizes
from dacle import probability as prob
from dacle.core import DacleConfig, DacleCore
from dacle.detectability import (
    Detectability,
    geometric_pd,
    pd_of_pixels,
    pixels_on_target,
    share_in_view,
)
from dacle.scenario import IR_PD, IR_PF, look_at_view, section5_story, story_records
from dacle.tracker import AlarmTracker, TrackerConfig

FIRE = np.array([100.0, 100.0, 0.0])
SMALL_COV = np.diag([1.0, 1.0, 0.25])


def _view_from(distance: float, elevation_deg: float, target=FIRE):
    el = math.radians(elevation_deg)
    pos = target + distance * np.array([math.cos(el), 0.0, math.sin(el)])
    return look_at_view(0.0, "heliv", "ir", pos, target, pd=0.99, pf=0.03)


def _pd(view, cov=SMALL_COV) -> float:
    return float(geometric_pd(view, FIRE[None], cov[None], 0.99, 0.03, Detectability())[0])


def test_a_far_look_says_little_and_a_near_one_nearly_all() -> None:
    near, far = _pd(_view_from(40.0, 40.0)), _pd(_view_from(150.0, 40.0))
    assert near > 0.9 and far == pytest.approx(0.03)  # P_F: no information at all
    assert prob.missed_llr(far, 0.03) == pytest.approx(0.0)
    ds = np.linspace(20.0, 200.0, 30)
    pds = [_pd(_view_from(d, 40.0)) for d in ds]
    assert np.all(np.diff(pds) <= 1e-12)  # never more informative further away


def test_a_grazing_look_says_little() -> None:
    assert _pd(_view_from(40.0, 3.0)) < 0.4 < 0.9 < _pd(_view_from(40.0, 30.0))


def test_share_of_the_uncertainty_inside_the_image() -> None:
    v = _view_from(40.0, 40.0)  # footprint about 30 m wide
    small = share_in_view(v, FIRE[None], SMALL_COV[None])[0]
    big = share_in_view(v, FIRE[None], np.diag([900.0, 900.0, 1.0])[None])[0]
    off = share_in_view(v, (FIRE + [0.0, 25.0, 0.0])[None], np.diag([100.0, 100.0, 1.0])[None])[0]
    assert small == 1.0 and 0.0 < big < 0.6 and 0.0 < off < 0.9


def test_pixels_on_target_and_the_detector_curve() -> None:
    m = Detectability(fire_radius=0.5)
    n40 = pixels_on_target(440.0, np.array([40.0]), np.array([math.radians(45)]), m)[0]
    n80 = pixels_on_target(440.0, np.array([80.0]), np.array([math.radians(45)]), m)[0]
    assert n40 == pytest.approx(4 * n80)  # 1/d²
    assert pd_of_pixels(np.array([m.n50]), m)[0] == pytest.approx(0.5)
    # the fit recovers a known curve from object-level outcomes
    rng = np.random.default_rng(0)
    sizes = np.exp(rng.uniform(0.0, np.log(300.0), 3000))
    truth = 0.97 / (1.0 + (12.0 / sizes) ** (1 / 0.3))
    found = rng.random(3000) < truth
    n50, width, pd_max = fit_logistic(sizes, found)
    assert n50 == pytest.approx(12.0, rel=0.15) and width == pytest.approx(0.3, abs=0.1)
    assert pd_max == pytest.approx(0.97, abs=0.03)


def test_object_sizes_count_connected_fires() -> None:
    truth = np.zeros((20, 20), bool)
    truth[2:4, 2:4] = True  # 4 px, found
    truth[10:15, 10:13] = True  # 15 px, missed
    det = np.zeros_like(truth)
    det[3, 3] = True
    sizes, found = object_sizes([truth], [det])
    assert sorted(zip(sizes.tolist(), found.tolist(), strict=True)) == [(4.0, True), (15.0, False)]


def test_a_miss_from_far_does_not_discard_a_small_fire_alarm() -> None:
    """The issue's failure: one look "in view but not seen" discarded a small fire's alarm."""
    for geometric, expected in ((True, "tentative"), (False, "discarded")):
        tr = AlarmTracker(TrackerConfig(geometric_pd=geometric))
        tr.process_frame(0.0, "heliv", "ir", IR_PD, IR_PF, FIRE[None], SMALL_COV[None], None)
        (track,) = tr.tracks.values()
        for k in range(4):  # misses from four far viewpoints (140 m)
            v = _view_from(140.0, 35.0)
            a = math.radians(30.0 * k)
            pos = FIRE + 140.0 * np.array([math.cos(a) * 0.82, math.sin(a) * 0.82, 0.57])
            v = look_at_view(1.0 + k, "heliv", "ir", pos, FIRE, frame_seq=k + 1)
            tr.process_frame(1.0 + k, "heliv", "ir", IR_PD, IR_PF, np.zeros((0, 3)), [], v)
        assert track.status == expected


def _run(config: DacleConfig):
    story = section5_story(0)
    core = DacleCore(config)
    for rec in story_records(story):
        core.process(rec)
    core.flush()
    alarms = {a.id: a for a in core.tracker.alarms() if "marvin/firesensor" in a.sources}
    true = min(alarms.values(), key=lambda a: np.linalg.norm(a.position - story.fire))
    return story, core, alarms, true


def test_paper_switch_reproduces_the_equations_on_the_recorded_story() -> None:
    """One recorded sequence (the §5 story), two configurations: the defaults and the paper's
    equations literally. Both tell the story; the paper's fuses every frame as independent."""
    story, _, alarms_d, true_d = _run(DacleConfig())
    _, core_p, alarms_p, true_p = _run(
        DacleConfig(tracker=TrackerConfig.paper(), grid_alarm_std=0.0)
    )
    for alarms, true in ((alarms_d, true_d), (alarms_p, true_p)):
        assert true.status == "confirmed"
        assert np.linalg.norm(true.position[:2] - story.fire[:2]) < 3.0
        assert all(a.status == "discarded" for a in alarms.values() if a.id != true.id)
    # eqs. 9-10 literally: every IR measure adds its information (C_m / N with the grid)
    track = core_p.tracker.tracks[true_p.id]
    n_ir = sum(look.m for look in track.looks["heliv/ir"])
    looks = track.looks["heliv/ir"]
    assert n_ir >= 15 and all(look.n == 1 for look in looks)  # one vote per frame
    misses = sum(1 for look in looks if look.m == 0)  # frames "in view" without a measure
    Y = np.linalg.inv(track.grid.cov) + n_ir * np.linalg.inv(np.diag([9.0, 9.0, 1.0]))
    np.testing.assert_allclose(true_p.cov, np.linalg.inv(Y), rtol=1e-9)
    # eqs. 11-12 literally: logit p = logit p_grid + Σ frames log(P_D/P_F) or log((1-P_D)/(1-P_F))
    for look in looks:
        eq = prob.detected_llr(1 - 1e-9, IR_PF) if look.m else prob.missed_llr(1 - 1e-9, IR_PF)
        assert look.llr_sum == pytest.approx(float(eq), rel=1e-6)
    lo = prob.logodds(track.grid.p) + sum(look.llr_sum for look in looks)
    assert prob.logodds(track.p) == pytest.approx(lo, abs=1e-3)  # the grid moves on slightly
    assert misses <= 1
    # the defaults count a viewpoint once: a larger, honest covariance
    assert np.trace(true_d.cov) > 2 * np.trace(true_p.cov)


def test_characterize_reports_pd_against_pixels(capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from deploy.cli import main

    args = ["characterize", "--sensor", "ir", "--sim", "4", "--jpeg-quality", "75"]
    assert main([*args, "--looks", "75", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    px = doc["pd_vs_pixels"]
    seen = [b for b in px["bins"] if b["objects"]]
    assert sum(b["objects"] for b in seen) >= 60 and "looks" in px["set"]
    assert all(b["pd"] < 0.5 for b in seen if b["pixels_to"] <= 6)  # below min_area: missed
    assert all(b["pd"] > 0.9 for b in seen if b["pixels_from"] >= 64)  # large: found
    assert 2.0 < px["n50"] < 60.0


def _ghost_patrol(config: TrackerConfig, *, others: bool = False) -> set[str]:
    """Heliv's IR sees a 4 m sun-heated patch (the sunlit rocks) from three sides 60 m away;
    its visual camera, at the same moments, sees nothing there. The statuses of the alarms.
    ``others``: another vehicle's camera streams too (elsewhere): Heliv is not alone."""
    from dacle.detectability import equivalent_radius, look_geometry

    tr = AlarmTracker(config)
    if others:
        tr.process_frame(0.0, "marvin", "photo", 0.9, 0.02, np.zeros((0, 3)), [], None)
    model = config.detectability
    for k, azimuth in enumerate((0.0, 60.0, 120.0)):
        a = math.radians(azimuth)
        pos = FIRE + 60.0 * np.array([math.cos(a) * 0.8, math.sin(a) * 0.8, 0.6])
        for f in range(5):
            t = 10.0 * k + f
            seq = 5 * k + f
            ir = look_at_view(t, "heliv", "ir", pos, FIRE, frame_seq=seq)
            d, el = look_geometry(ir, FIRE[None])
            focal = ir.camera.K[0, 0]
            # the blob area a 4 m patch covers from here, through the same formula
            area = pixels_on_target(focal, d, el, model, radius=np.array([4.0]))
            assert equivalent_radius(focal, d, el, area, model)[0] == pytest.approx(4.0)
            tr.process_frame(t, "heliv", "ir", IR_PD, IR_PF, FIRE[None], SMALL_COV[None], ir, area)
            vis = look_at_view(t, "heliv", "visual", pos, FIRE, frame_seq=seq, pd=0.95, pf=0.01)
            tr.process_frame(t, "heliv", "visual", 0.95, 0.01, np.zeros((0, 3)), [], vis)
    return {track.status for track in tr.tracks.values()}


def test_a_hot_patch_the_visual_camera_never_sees_is_not_confirmed() -> None:
    """An alarm's measured extent is what a miss expects: the visual camera would have seen a
    4 m fire from 60 m, so its misses discard the alarm. Expecting only the smallest fire
    (0.3 m, a few pixels), the same misses say nothing, and a lone Heliv's IR confirms the
    ghost from its three viewpoints. With another vehicle in the fleet, Heliv is one witness."""
    assert "confirmed" not in _ghost_patrol(TrackerConfig())
    no_extent = TrackerConfig(detectability=Detectability(extent_share=0.0))
    assert "confirmed" in _ghost_patrol(no_extent)
    assert "confirmed" not in _ghost_patrol(no_extent, others=True)
