"""``comets replay FILE``: re-run DACLE offline on a recording and compare with the live alarms.

The records DACLE consumed (fire-sensor readings, AIIP measures and views) are fed, in
recording order, to a fresh :class:`dacle.core.DacleCore` with the same configuration, and its
reorder window is released where the live DACLE released it (at each of its recorded lockstep
acknowledgements). The last state it publishes for each alarm is compared with the last
``dacle/alarms/<id>`` record of the live run. Because DACLE fuses in sensing-time order with ties
broken by key and sequence, the offline run fuses the same measures in the same order and
publishes the same alarms.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from comets_core.dem import DEM
from comets_core.lockstep import progress_key
from comets_core.messages import Alarm
from dacle.core import DacleConfig, DacleCore, Inbound, classify
from deploy.nodes import DACLE
from deploy.recording import read_recording


@dataclass
class ReplayResult:
    alarms: list[Alarm]  # the offline run's last published state of each alarm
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
    published: dict[str, Any] = {}
    consumed = 0
    stepped = False

    def keep(outs: list[Any]) -> None:
        for o in outs:
            if o.key.startswith("dacle/alarms/"):
                published[o.key] = o.value

    for key, env in read_recording(path):
        if key.startswith("dacle/alarms/"):
            recorded[key] = env.value
            continue
        if key == progress_key(DACLE):
            stepped = True
            # the live DACLE released its reorder window at each lockstep step, just before
            # acknowledging it: release here too, so alarms are published in the same batches
            keep(core.drain())
            continue
        if classify(key) is None:
            continue
        consumed += 1
        keep(core.process(Inbound(key, env.value, env.writer, env.seq, env.incarnation)))
    if not stepped:  # a free-running recording: what is still in the window, at the end
        keep(core.flush())

    def alarms(values: dict[str, Any]) -> list[Alarm]:
        return sorted((Alarm.from_dict(v) for v in values.values()), key=lambda a: a.id)

    # what DACLE published, offline and live: the last state of each alarm slot
    return ReplayResult(alarms(published), alarms(recorded), consumed, core.rejected)
