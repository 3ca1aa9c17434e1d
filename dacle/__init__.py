"""DACLE: detection, alarm confirmation, localization and evaluation (paper §4).

One concept per module (read the tree to find an equation):

========================  ==============================================================
``dacle.sensor_model``    fire-sensor ``P_D``/``P_F`` over range and off-axis angles (§4.1.2)
``dacle.grid``            probability grid, eqs. 4-6, FoV window update, alarm extraction
``dacle.probability``     eqs. 3, 11, 12 (and their log-odds forms)
``dacle.hypothesiser``    eq. 8 Mahalanobis gate, kd-tree pruned
``dacle.associator``      gated nearest neighbour, nearest measure per UAV (§4.2.2)
``dacle.fusion``          information-form fusion, eqs. 9-10
``dacle.visibility``      eq. 12's "alarm in view" (image, front, range, terrain)
``dacle.tracker``         the alarm tracker composing them (merges, looks, confirm/discard)
``dacle.core``            DacleCore: validation, reorder window, outputs (pure state machine)
``dacle.journal``         append-only journal + snapshots
``dacle.durable``         DurableCore: the core behind the journal (restart after kill -9)
``dacle.node``            DacleNode: the only module that touches the blackboard
``dacle.scenario``        seeded scripted inputs, the §5 story
========================  ==============================================================
"""

from dacle.associator import Association, associate_nearest
from dacle.core import DacleConfig, DacleCore, Inbound, Outbound
from dacle.durable import DurableCore
from dacle.fusion import fuse, fuse_one
from dacle.grid import FireGrid, GridAlarm
from dacle.hypothesiser import PAPER_GATE, gate, gate_dense
from dacle.probability import initial_probability, update_detected, update_missed
from dacle.sensor_model import FireSensorModel
from dacle.tracker import AlarmTracker, TrackerConfig
from dacle.visibility import alarms_in_view

__all__ = [
    "PAPER_GATE",
    "AlarmTracker",
    "Association",
    "DacleConfig",
    "DacleCore",
    "DacleNode",
    "DurableCore",
    "FireGrid",
    "FireSensorModel",
    "GridAlarm",
    "Inbound",
    "Outbound",
    "TrackerConfig",
    "alarms_in_view",
    "associate_nearest",
    "fuse",
    "fuse_one",
    "gate",
    "gate_dense",
    "initial_probability",
    "update_detected",
    "update_missed",
]


def __getattr__(name: str):  # DacleNode lazily: importing dacle must not need the blackboard
    if name == "DacleNode":
        from dacle.node import DacleNode

        return DacleNode
    raise AttributeError(f"module 'dacle' has no attribute {name!r}")
