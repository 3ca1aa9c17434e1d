"""The blackboard recovers from the two network faults of the fault profiles: a router killed
and restarted, and a partition of the fleet longer than the liveliness lease. The tests check
that recovery happens (every client hears every other again; every replica catches up with
its writers); how fast is a benchmark figure (``comets bench links``), not asserted here."""

from __future__ import annotations

import math

import pytest

from benchmarks.links_recovery import partition_heal_agreement, router_restart_rejoin


@pytest.mark.slow
def test_every_client_is_back_after_the_router_is_killed_and_restarted() -> None:
    result = router_restart_rejoin(clients=3, down_s=1.0, timeout=20.0)
    assert math.isfinite(result["seconds"]), result
    assert result["failed_writes"] == 0, result


@pytest.mark.slow
def test_every_replica_catches_up_after_a_partition_heals() -> None:
    # 3 s: longer than the 2 s lease, so both sides saw the other leave before the heal
    result = partition_heal_agreement(uavs=2, cut_s=3.0, timeout=20.0)
    assert math.isfinite(result["seconds"]), result
    assert result["failed_writes"] == 0, result
