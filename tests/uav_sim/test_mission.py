"""The §5 mission in one process: World + AIIP (IR) + DACLE core + control centre (slow)."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytestmark = pytest.mark.slow


def test_lousa_mission_detects_confirms_and_observes_the_fire():
    pytest.importorskip("dacle.core")
    pytest.importorskip("aiip.pipeline")
    from aiip.detector import FireDetector
    from aiip.pipeline import FrameProcessor
    from comets_core import keys
    from comets_core.messages import Event
    from dacle.core import DacleConfig, DacleCore, Inbound
    from uav_sim.control_centre import ControlCentre
    from uav_sim.control_config import ControlCentreConfig
    from uav_sim.world import World

    w = World("lousa", cameras={"heliv/ir"})
    s, a = w.scenario, w.scenario.area
    core = DacleCore(
        DacleConfig(
            grid_origin=(a.e_min, a.n_min),
            grid_shape=(int(a.n_max - a.n_min), int(a.e_max - a.e_min)),
        ),
        w.dem,
    )
    cc = ControlCentre(
        a,
        w.ground_height,
        {v.name: v.type for v in s.vehicles},
        ControlCentreConfig(search_altitude=s.search_altitude, search_spacing=s.search_spacing),
    )
    for v in w.vehicles.values():
        cc.on_pose(v.pose(0.0))
    for task in cc.start(0.0):
        w.set_task(task)
    proc = FrameProcessor(FireDetector.load("ir"), w.dem)
    seq = frame_no = 0
    events: list[Event] = []
    stages = []
    observe_t = None
    separation, bearings = math.inf, []
    while w.t < 1500 and (observe_t is None or w.t < observe_t + 90):
        out = w.step(1.0)
        records = [(keys.uav_firesensor(r.uav), r.to_dict(), r.uav) for r in out.readings]
        for p in out.poses:
            for task in cc.on_pose(p):  # revisits, resumed search, sweep end
                w.set_task(task)
        for f in out.frames:
            frame_no += 1  # DACLE pairs a frame's measures with its view by this number
            res = proc.process(f, frame_no)
            writer = f"aiip-{f.uav}-{f.cam}"
            records.append((keys.aiip_measures(f.uav, f.cam), res.measures.to_dict(), writer))
            records.append((keys.aiip_view(f.uav, f.cam), res.view.to_dict(), writer))
        for key, value, writer in records:
            seq += 1
            for o in core.process(Inbound(key, value, writer, seq, 0), now=w.t):
                if o.key == keys.DACLE_EVENTS:
                    e = Event.from_dict(o.value)
                    events.append(e)
                    for task in cc.on_event(e):
                        w.set_task(task)
        stages.append(cc.stage)
        if cc.stage == "observation" and observe_t is None:
            observe_t = w.t
        if observe_t is not None:
            m, h = (w.vehicles[n].state.position for n in ("marvin", "heliv"))
            separation = min(separation, float(np.linalg.norm(m - h)))
            fire_xy = w.fire_positions()[0][:2]
            bearings.append(math.atan2(*(h[:2] - fire_xy)[::-1]))
    assert "confirmation" in stages and observe_t is not None
    fire = w.fire_positions()[0]
    confirmed = [al for al in core.tracker.alarms() if al.status == "confirmed"]
    assert confirmed
    assert all(np.linalg.norm(al.position[:2] - fire[:2]) < 5.0 for al in confirmed)
    assert any(e.type == "discarded" for e in events)  # a UV false alarm discarded by IR
    # Observation: both helicopters orbit the fire, never closer than the vertical separation
    # of their orbits (they start 120° apart; the faster one may catch the other up).
    assert separation >= 0.8 * ControlCentreConfig().observe_separation
    turned = np.sum(np.diff(np.unwrap(bearings)))
    assert turned > math.radians(90.0)  # Heliv went round the fire, counter-clockwise
