"""``comets replay FILE``: re-run DACLE offline on a recording and compare with the live alarms.

The records DACLE consumed (fire-sensor readings, AIIP measures and views) are fed, in
recording order, to a fresh :class:`dacle.core.DacleCore` with the same configuration; its
final alarms are compared with the last ``dacle/alarms/<id>`` records of the live run. Because
DACLE fuses in sensing-time order with ties broken by key and sequence, the offline run fuses
the same measures in the same order and gives the same alarms.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from comets_core.dem import DEM
from comets_core.messages import Alarm
from dacle.core import DacleConfig, DacleCore, Inbound, classify
from deploy.recording import read_recording


@dataclass
class ReplayResult:
    alarms: list[Alarm]  # from the offline run
    recorded: list[Alarm]  # the live run's final alarm states
    consumed: int  # records fed to DACLE
    rejected: int

    def max_position_difference(self) -> float:
        """Largest distance (m) between matching alarms; inf if the id sets differ."""
        live = {a.id: a for a in self.recorded}
        if {a.id for a in self.alarms} != set(live):
            return float("inf")
        if not self.alarms:
            return 0.0
        return max(float(np.linalg.norm(a.position - live[a.id].position)) for a in self.alarms)

    def same_statuses(self) -> bool:
        live = {a.id: a.status for a in self.recorded}
        return {a.id: a.status for a in self.alarms} == live


def replay(
    path: str | Path, config: DacleConfig | None = None, dem: DEM | None = None
) -> ReplayResult:
    core = DacleCore(config, dem)
    recorded: dict[str, Any] = {}
    consumed = 0
    for key, env in read_recording(path):
        if key.startswith("dacle/alarms/"):
            recorded[key] = env.value
            continue
        if classify(key) is None:
            continue
        consumed += 1
        core.process(Inbound(key, env.value, env.writer, env.seq, env.incarnation))
    core.flush()
    live = sorted((Alarm.from_dict(v) for v in recorded.values()), key=lambda a: a.id)
    return ReplayResult(core.tracker.alarms(), live, consumed, core.rejected)
