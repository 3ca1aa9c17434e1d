"""DacleCore: the paper's §5 story end to end, bad records, ordering, duplicates."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from comets_core.messages import Alarm, Event, FireMeasure, Grid, Measures
from dacle.core import DacleConfig, DacleCore, Inbound
from dacle.scenario import look_at_view, nadir_reading, section5_story, story_records
from dacle.tracker import TrackerConfig


@pytest.fixture(scope="module")
def story_run():
    story = section5_story(0)
    core = DacleCore(dem=story.dem)
    outs = []
    for rec in story_records(story):
        outs += core.process(rec)
    outs += core.flush()
    return story, core, outs


def test_section5_story_ends_as_the_paper(story_run) -> None:
    story, core, outs = story_run
    events = [Event.from_dict(o.value) for o in outs if o.key == "dacle/events"]
    detected = [e for e in events if e.type == "detected"]
    assert len(detected) == 3  # three fire-sensor alarms (Figure 15 left)
    for e in detected:  # all during the search, before any infrared frame
        assert e.t <= story.search_end
    alarms = [a for a in core.tracker.alarms() if a.n_measures or a.status != "discarded"]
    alarms = {a.id: a for a in core.tracker.alarms() if "marvin/firesensor" in a.sources}
    assert len(alarms) == 3
    true = min(alarms.values(), key=lambda a: np.linalg.norm(a.position - story.fire))
    assert true.status == "confirmed" and true.p > 0.9
    assert np.linalg.norm(true.position[:2] - story.fire[:2]) < 3.0
    for a in alarms.values():
        if a.id != true.id:
            assert a.status == "discarded" and a.p < 0.2
            assert min(np.linalg.norm(a.position - h) for h in story.hot_spots) < 10.0
    assert [e.type for e in events if e.alarm == true.id].count("confirmed") == 1
    assert core.rejected == 0


def test_section5_story_standard_deviations_shrink_as_figure17(story_run) -> None:
    story, core, outs = story_run
    true_id = min(
        (a for a in core.tracker.alarms() if "marvin/firesensor" in a.sources),
        key=lambda a: np.linalg.norm(a.position - story.fire),
    ).id
    samples = [Alarm.from_dict(o.value) for o in outs if o.key == f"dacle/alarms/{true_id}"]
    ir = [a for a in samples if a.t > story.search_end]
    before = [a for a in samples if a.t <= story.search_end][-1]
    std = np.array([np.sqrt(np.diag(a.cov)) for a in ir])
    assert len(ir) >= 10
    assert np.all(np.diff(std, axis=0) <= 1e-9)  # every IR frame reduces E, N and U sigma
    s0 = np.sqrt(np.diag(before.cov))
    assert np.all(std[-1][:2] < 0.5 * s0[:2])  # "the initial errors are high", then refined
    assert std[-1][0] < 2.0 and std[-1][1] < 2.0  # Table II: 1.5 m and 2 m


def test_grid_is_published_downsampled(story_run) -> None:
    _, core, outs = story_run
    grids = [Grid.from_dict(o.value) for o in outs if o.key == "dacle/grid"]
    assert grids and grids[-1].probabilities.shape == (100, 78)
    assert grids[-1].resolution == 4.0
    assert all(o.channel == "telemetry" for o in outs if o.key == "dacle/grid")


def _measures(t, seq, x, cov=None, uav="heliv", pd=1.0, pf=0.089) -> Inbound:
    cov = np.diag([4.0, 4.0, 1.0]) if cov is None else cov
    m = Measures(
        t, uav, "ir", seq, pd, pf, (FireMeasure(np.asarray(x, float), cov, np.zeros(2), 5.0),)
    )
    return Inbound(f"aiip/{uav}/ir/measures", m.to_dict(), f"aiip-{uav}", seq)


def test_bad_records_are_rejected_counted_and_dacle_keeps_running() -> None:
    core = DacleCore(DacleConfig(known_uavs=("heliv", "marvin")))
    good = _measures(10.0, 0, [50.0, 50.0, 0.0])
    core.process(good)
    nan = good.value | {"measures": [good.value["measures"][0] | {"position": [np.nan, 0, 0]}]}
    bad_cov = good.value["measures"][0] | {"cov": np.diag([1.0, -1.0, 1.0])}
    asym = good.value["measures"][0] | {"cov": np.array([[1.0, 0.5, 0], [0, 1, 0], [0, 0, 1]])}
    records = [
        Inbound("aiip/heliv/ir/measures", nan, "aiip-heliv", 1),
        Inbound("aiip/heliv/ir/measures", good.value | {"measures": [bad_cov]}, "aiip-heliv", 2),
        Inbound("aiip/heliv/ir/measures", good.value | {"measures": [asym]}, "aiip-heliv", 3),
        _measures(11.0, 4, [1.0, 2.0, 0.0], uav="ghost"),  # unknown UAV
        _measures(1e6, 5, [1.0, 2.0, 0.0]),  # far in the future
        Inbound("aiip/heliv/ir/measures", {"t": "soon"}, "aiip-heliv", 6),
        Inbound("aiip/heliv/ir/measures", "not a dict", "aiip-heliv", 7),
        Inbound("aiip/karma/ir/measures", good.value, "aiip-heliv", 8),  # key says karma
        Inbound("uav/heliv/pose", {}, "heliv", 1),
        _measures(12.0, 9, [1.0, 2.0, 0.0], pd=0.1, pf=0.3),  # uninformative sensor
    ]
    for r in records:
        assert core.process(r) == []
    c = core.counts
    assert c["rejected:invalid_measures"] == 5
    assert c["rejected:unknown_uav"] == 1 and c["rejected:future"] == 1
    assert c["rejected:key_mismatch"] == 1 and c["rejected:unknown_key"] == 1
    assert c["rejected:uninformative_pd_pf"] == 1
    assert core.rejected == 10
    assert any("not positive-definite" in e for e in core.errors)
    # still running: a good frame is fused
    core.process(_measures(12.0, 10, [50.5, 50.0, 0.0]))
    core.flush()
    (track,) = core.tracker.tracks.values()
    assert track.n_measures == 2


def test_duplicates_are_not_counted_twice() -> None:
    core = DacleCore()
    r = _measures(1.0, 0, [10.0, 10.0, 0.0])
    core.process(r)
    core.process(r)
    core.flush()
    assert core.counts["duplicate"] == 1
    assert next(iter(core.tracker.tracks.values())).n_measures == 1


def test_sensing_time_order_and_late_data_still_fused() -> None:
    core = DacleCore(DacleConfig(reorder_window=5.0))
    a = _measures(10.0, 0, [10.0, 10.0, 0.0])
    b = _measures(8.0, 1, [10.5, 10.0, 0.0])  # sensed earlier, arrives later: reordered
    assert core.process(a) == []  # waits in the window
    core.process(b)
    core.process(_measures(30.0, 2, [200.0, 200.0, 0.0]))  # releases both, in sensing order
    first = min(core.tracker.tracks.values(), key=lambda t: t.id)
    assert first.n_measures == 2
    assert first.looks["heliv/ir"][0].t0 == 8.0
    core.process(_measures(9.0, 3, [10.2, 10.0, 0.0]))  # beyond the window: late, still fused
    core.process(_measures(60.0, 4, [300.0, 300.0, 0.0]))
    assert core.counts["late"] == 1 and first.n_measures == 3


def test_view_arriving_after_its_measures() -> None:
    core = DacleCore(DacleConfig(reorder_window=0.0, tracker=TrackerConfig(geometric_pd=False)))
    fire = np.array([100.0, 100.0, 0.0])
    for k, r in enumerate(
        [nadir_reading(0.0, "marvin", fire + [0, 0, 30], 0.0, True) for _ in range(6)]
    ):
        core.process(Inbound("uav/marvin/firesensor", r.to_dict(), "marvin", k))
    (grid_track,) = core.tracker.tracks.values()
    m = Measures(1.0, "heliv", "ir", 5, 1.0, 0.089, ())
    core.process(Inbound("aiip/heliv/ir/measures", m.to_dict(), "aiip-heliv", 0))
    p_before = grid_track.p
    v = look_at_view(1.0, "heliv", "ir", fire + [40, 0, 30], fire, frame_seq=5)
    core.process(Inbound("aiip/heliv/ir/view", v.to_dict(), "aiip-heliv", 1))
    core.process(Inbound("aiip/heliv/ir/view", v.to_dict(), "aiip-heliv", 1))  # duplicate
    assert grid_track.p < p_before and grid_track.status == "discarded"


def test_record_identity_includes_the_key() -> None:
    """The blackboard numbers records per slot: measures #5 and view #5 of one writer differ."""
    core = DacleCore(DacleConfig(reorder_window=0.0))
    fire = np.array([100.0, 100.0, 0.0])
    m = _measures(1.0, 5, fire)
    v = look_at_view(1.0, "heliv", "ir", fire + [40, 0, 30], fire, frame_seq=5)
    core.process(m)
    core.process(Inbound("aiip/heliv/ir/view", v.to_dict(), m.writer, m.seq))
    assert core.counts.get("duplicate", 0) == 0 and core.counts["accepted:view"] == 1


def test_seen_ids_are_bounded_and_exact_within_the_window() -> None:
    from dacle.core import SeenIds

    seen = SeenIds(window=100)
    for q in range(0, 5000, 2):  # every other record of one slot
        seen.add(("k", "w", 1, q))
    assert ("k", "w", 1, 4998) in seen and ("k", "w", 1, 4997) not in seen
    assert ("k", "w", 1, 5000) not in seen  # newer
    assert ("k", "w", 1, 10) in seen  # far behind: counted as seen
    assert ("k", "w", 2, 4998) not in seen and ("other", "w", 1, 4998) not in seen
    ((top, taken),) = seen.runs().values()
    assert top == 4998 and taken == list(range(4998, 4898, -2))  # exact within the window
    # the window's bits, not a set of numbers: a few hundred bytes for any number of records
    assert sys.getsizeof(seen._slots[("k", "w", 1)][1]) <= 100 // 8 + 40
    for q in (10**18, 10**18 + 3):  # a jump far ahead does not grow a huge integer
        seen.add(("k", "w", 1, q))
    assert ("k", "w", 1, 10**18) in seen and ("k", "w", 1, 10**18 + 1) not in seen
    assert sys.getsizeof(seen._slots[("k", "w", 1)][1]) <= 100 // 8 + 40
