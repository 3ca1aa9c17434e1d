"""The mission's end follows the observation round: observe_time after the last fire's turn."""

from __future__ import annotations

import threading
from types import SimpleNamespace

import numpy as np

from comets_core.messages import Task
from deploy.monitor import MissionMonitor
from uav_sim.scenario import load_scenario


def _observe(t: float, uav: str, alarm: int) -> SimpleNamespace:
    task = Task(t, uav, "observe", np.zeros((1, 3)), np.zeros(3), alarm)
    return SimpleNamespace(value=task.to_dict())


def test_each_new_fire_observed_moves_the_end_and_the_simulators_stop() -> None:
    mon = MissionMonitor(load_scenario("lousa"), ["sim"])
    mon.progress["sim"] = 0.0
    stops: list[float] = []
    result: list[str] = []
    runner = threading.Thread(
        target=lambda: result.append(
            mon.supervise(observe_time=60.0, max_sim_time=1000.0, stop_at=stops.append, say=None)
        )
    )
    runner.start()
    try:
        mon._on_task(_observe(100.0, "heliv", 1))
        mon._on_task(_observe(100.0, "marvin", 1))
        mon.progress["sim"] = 120.0
        _wait(lambda: bool(stops) and stops[-1] == 160.0)
        mon._on_task(_observe(155.0, "heliv", 3))  # the round's next fire, before 160 s
        mon._on_task(_observe(170.0, "heliv", 3))  # a re-plan of the same fire: no new end
        _wait(lambda: bool(stops) and stops[-1] == 215.0)
        mon.progress["sim"] = 215.0
        runner.join(timeout=10.0)
    finally:
        mon.progress["sim"] = 1000.0
        runner.join(timeout=10.0)
    assert result == ["observation done"]
    assert stops == [1000.0, 160.0, 215.0]
    assert mon.observing_since == 100.0 and mon.observe_starts == {1: 100.0, 3: 155.0}


def _wait(cond, timeout: float = 10.0) -> None:
    done = threading.Event()
    for _ in range(int(timeout / 0.01)):
        if cond():
            return
        done.wait(0.01)
    raise AssertionError("condition not met")
