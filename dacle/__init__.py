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
``dacle.snapshot``        the snapshot and journal entries as versioned plain data
``dacle.durable``         DurableCore: the core behind the journal (restart after kill -9)
``dacle.node``            DacleNode: the only module that touches the blackboard
``dacle.scenario``        seeded scripted inputs, the §5 story
========================  ==============================================================

The names below are the package's public surface, loaded on first use (``lazy_loader``, as
scikit-image does): importing :mod:`dacle` stays cheap and does not need the blackboard.
"""

import lazy_loader as lazy

__getattr__, __dir__, __all__ = lazy.attach(
    __name__,
    submod_attrs={
        "associator": ["Association", "associate_nearest"],
        "core": ["DacleConfig", "DacleCore", "Inbound", "Outbound"],
        "durable": ["DurableCore"],
        "fusion": ["fuse", "fuse_one"],
        "grid": ["FireGrid", "GridAlarm"],
        "hypothesiser": ["PAPER_GATE", "gate", "gate_dense"],
        "node": ["DacleNode"],
        "probability": ["initial_probability", "update_detected", "update_missed"],
        "sensor_model": ["FireSensorModel"],
        "tracker": ["AlarmTracker", "TrackerConfig"],
        "visibility": ["alarms_in_view"],
    },
)
