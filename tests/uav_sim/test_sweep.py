"""Acceptance: the lousa fire-sensor sweep yields three grid alarms, one of them the fire."""

from __future__ import annotations

import numpy as np
import pytest

from uav_sim.control_centre import ControlCentre
from uav_sim.world import World


@pytest.fixture(scope="module")
def sweep():
    w = World("lousa", cameras=False)
    s = w.scenario
    cc = ControlCentre.for_scenario(s, w.ground_height)
    for v in w.vehicles.values():
        cc.on_pose(v.pose(0.0))
    for task in cc.start(0.0):
        w.set_task(task)
    readings = []
    while w.t < 2000 and not w.vehicles["marvin"].task_done:
        out = w.step(2.0)
        for p in out.poses:
            for task in cc.on_pose(p):  # revisits, resumed search, sweep end
                w.set_task(task)
        readings += out.readings
    return w, readings


def _footprint_centre(r):
    """Where the sensor axis meets the ground, roughly (flat ground at the fire's height)."""
    d = np.array(
        [np.cos(r.pitch) * np.cos(r.yaw), np.cos(r.pitch) * np.sin(r.yaw), np.sin(r.pitch)]
    )
    t = (200.0 - r.position[2]) / d[2]
    return r.position[:2] + t * d[:2]


def test_sweep_covers_area_every_two_seconds(sweep):
    w, readings = sweep
    assert w.vehicles["marvin"].task_done
    times = np.array([r.t for r in readings])
    assert np.allclose(np.diff(times), 2.0)
    assert all(r.max_range > 0 and r.h_aperture > 0 for r in readings)


def test_detections_form_three_clusters_one_at_the_fire(sweep):
    from scipy.cluster.hierarchy import fcluster, linkage

    w, readings = sweep
    det = np.array([_footprint_centre(r) for r in readings if r.detection])
    assert len(det) >= 6
    labels = fcluster(linkage(det, "single"), t=45.0, criterion="distance")
    centres = np.array([det[labels == k].mean(axis=0) for k in np.unique(labels)])
    assert len(centres) == 3
    fire = w.fire_positions()[0, :2]
    assert np.min(np.linalg.norm(centres - fire, axis=1)) < 20.0


def test_dacle_grid_raises_three_alarms_one_the_fire(sweep):
    grid_mod = pytest.importorskip("dacle.grid")
    w, readings = sweep
    a = w.scenario.area
    rows, cols = int(a.n_max - a.n_min), int(a.e_max - a.e_min)
    e, n = np.meshgrid(a.e_min + np.arange(cols) + 0.5, a.n_min + np.arange(rows) + 0.5)
    grid = grid_mod.FireGrid(
        origin=(a.e_min, a.n_min), shape=(rows, cols), heights=w.dem.height(e, n)
    )
    for r in readings:
        grid.update(r)
    alarms = grid.alarms(readings[-1].t)
    assert len(alarms) == 3
    fire = w.fire_positions()[0]
    dist = sorted(np.linalg.norm(al.position[:2] - fire[:2]) for al in alarms)
    assert dist[0] < 15.0 and dist[1] > 60.0  # one true alarm, two well-separated false ones
