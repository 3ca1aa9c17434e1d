"""Persistence: a restart (even after ``kill -9``) neither loses nor double-counts a measure."""

from __future__ import annotations

import json
import os
import pickle
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import dacle
from comets_core import keys
from dacle.core import DacleCore
from dacle.durable import DurableCore
from dacle.scenario import section5_story, story_records

REPO = Path(dacle.__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def story():
    s = section5_story(0)
    recs = story_records(s)
    core = DacleCore(dem=s.dem)
    events = []
    for r in recs:
        events += [o.value for o in core.process(r) if o.key == keys.DACLE_EVENTS]
    events += [o.value for o in core.flush() if o.key == keys.DACLE_EVENTS]
    return s, recs, core, events


def _summary(core: DacleCore) -> list[tuple]:
    return [
        (a.id, a.status, a.n_measures, tuple(np.round(a.position, 9)), round(a.p, 12))
        for a in core.tracker.alarms()
    ]


def _ev(values) -> list[tuple]:
    return [(float(v["t"]), v["type"], int(v["alarm"])) for v in values]


@pytest.mark.parametrize("snapshot_every", [10_000, 97])
def test_crash_and_redelivery_give_the_uninterrupted_result(tmp_path, story, snapshot_every):
    s, recs, ref, ref_events = story
    published = []
    d, pending = DurableCore.open(tmp_path, dem=s.dem, snapshot_every=snapshot_every, fsync=False)
    assert pending == []
    for r in recs[:700]:
        published += [o.value for o in d.handle(r) if o.key == keys.DACLE_EVENTS]
        d.published()
    del d  # a crash: no snapshot, no close
    d, pending = DurableCore.open(tmp_path, dem=s.dem, snapshot_every=snapshot_every, fsync=False)
    published += [o.value for o in pending if o.key == keys.DACLE_EVENTS]
    assert any(o.key.startswith("dacle/alarms/") for o in pending)  # state republished
    for r in recs:  # the blackboard delivers everything again: the first 700 are duplicates
        published += [o.value for o in d.handle(r) if o.key == keys.DACLE_EVENTS]
        d.published()
    published += [o.value for o in d.flush() if o.key == keys.DACLE_EVENTS]
    assert d.core.counts["duplicate"] == 700
    assert _summary(d.core) == _summary(ref)
    assert _ev(published) == _ev(ref_events)
    if snapshot_every < 1000:
        assert len(list(tmp_path.glob("journal.*.log"))) == 1  # old segments were removed


def test_unpublished_events_are_published_after_recovery(tmp_path, story):
    s, recs, ref, ref_events = story
    d, _ = DurableCore.open(tmp_path, dem=s.dem, fsync=False)
    out = []
    for r in recs:
        out += [o.value for o in d.handle(r) if o.key == keys.DACLE_EVENTS]
        if len(out) >= 3:
            break
        d.published()
    # killed after the 3rd event was emitted but before it was marked published
    d2, pending = DurableCore.open(tmp_path, dem=s.dem, fsync=False)
    again = [o.value for o in pending if o.key == keys.DACLE_EVENTS]
    assert _ev(again) == _ev(out[2:3]) or _ev(again) == _ev(out[-1:])


def test_torn_journal_tail_is_dropped(tmp_path, story):
    s, recs, _, _ = story
    d, _ = DurableCore.open(tmp_path, dem=s.dem, fsync=False)
    for r in recs[:50]:
        d.handle(r)
        d.published()
    d.close()
    (log,) = tmp_path.glob("journal.*.log")
    with open(log, "ab") as fh:
        fh.write(b"\x00\x00\x10\x00garbage")  # a frame cut by the kill
    d2, _ = DurableCore.open(tmp_path, dem=s.dem, fsync=False)
    assert d2.core.counts["accepted:reading"] == 50
    d2.handle(recs[50])
    d2.close()
    d3, _ = DurableCore.open(tmp_path, dem=s.dem, fsync=False)
    assert d3.core.counts["accepted:reading"] == 51


CHILD = textwrap.dedent(
    """
    import json, pickle, sys, time
    from comets_core import keys
    from dacle.durable import DurableCore

    state, records, outbox, result = sys.argv[1:5]
    with open(records, "rb") as fh:
        recs, dem = pickle.load(fh)
    d, pending = DurableCore.open(state, dem=dem, snapshot_every=150, fsync=False)
    with open(outbox, "a") as box:
        def publish(outs):
            for o in outs:
                if o.key == keys.DACLE_EVENTS:
                    v = o.value
                    box.write(json.dumps([float(v["t"]), v["type"], int(v["alarm"])]) + "\\n")
            box.flush()
            d.published()
        publish(pending)
        for i, r in enumerate(recs):
            publish(d.handle(r))
            print(i, flush=True)
            time.sleep(0.001)
        publish(d.flush())
    alarms = [(a.id, a.status, a.n_measures, list(map(float, a.position)), a.p)
              for a in d.core.tracker.alarms()]
    with open(result, "w") as fh:
        json.dump({"alarms": alarms, "duplicates": d.core.counts.get("duplicate", 0)}, fh)
    """
)


def test_kill_dash_nine_of_a_real_process(tmp_path, story):
    s, recs, ref, ref_events = story
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    data = tmp_path / "records.pkl"
    data.write_bytes(pickle.dumps((recs, s.dem)))
    state, outbox, result = tmp_path / "state", tmp_path / "outbox.jsonl", tmp_path / "r.json"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    args = [sys.executable, str(script), str(state), str(data), str(outbox), str(result)]
    child = subprocess.Popen(args, stdout=subprocess.PIPE, text=True, env=env)
    for line in child.stdout:
        if int(line) >= 650:
            break
    os.kill(child.pid, signal.SIGKILL)  # kill -9 in the middle of the run
    child.wait(timeout=10)
    assert child.returncode == -signal.SIGKILL and not result.exists()
    done = subprocess.run(args, stdout=subprocess.DEVNULL, env=env, timeout=120)
    assert done.returncode == 0
    got = json.loads(result.read_text())
    expect = [
        [a.id, a.status, a.n_measures, [float(v) for v in a.position], a.p]
        for a in ref.tracker.alarms()
    ]
    assert [g[:3] for g in got["alarms"]] == [e[:3] for e in expect]
    for g, e in zip(got["alarms"], expect, strict=True):
        np.testing.assert_allclose(g[3], e[3], atol=1e-9)
        assert g[4] == pytest.approx(e[4], abs=1e-12)
    assert got["duplicates"] >= 650  # everything re-delivered was recognised
    box = [tuple(json.loads(x)) for x in outbox.read_text().splitlines()]
    unique = list(dict.fromkeys(box))
    assert unique == _ev(ref_events)  # no event lost
    assert len(box) - len(unique) <= 1  # at most the one in flight at the kill
