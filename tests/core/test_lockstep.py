"""The lockstep barrier's watermark (comets_core/lockstep.py), on an in-memory board."""

from __future__ import annotations

from blackboard import MemoryBus
from comets_core.lockstep import StepBarrier, progress_key

MEASURES = "aiip/heliv/visual/measures"


def _declare(bus: MemoryBus, step: int, seq: int, incarnation: int) -> None:
    """The upstream AIIP acknowledges ``step`` with its last measures ``(seq, incarnation)``."""
    bus.board("aiip").write(
        progress_key("aiip"),
        {"step": step, "t": float(step), "outputs": {MEASURES: [seq, incarnation]}},
    )


def test_a_step_waits_for_the_declared_records_then_completes() -> None:
    bus = MemoryBus()
    barrier = StepBarrier(bus.board("dacle"), "dacle", upstream=["aiip"])
    _declare(bus, step=3, seq=4, incarnation=7)
    assert not barrier.wait(3, timeout=0.0)  # measures #4 not processed yet
    barrier.processed(MEASURES, 3, 7)
    assert not barrier.wait(3, timeout=0.0)
    barrier.processed(MEASURES, 5, 7)  # a newer record of the same writer covers #4
    assert barrier.wait(3, timeout=0.0)
    assert not barrier.wait(4, timeout=0.0)  # the AIIP has not acknowledged step 4


def test_a_restarted_writers_records_are_not_covered_by_its_predecessors() -> None:
    """A restarted AIIP counts its sequence numbers from 1 again: its predecessor's #50, which
    the consumer processed, must not stand for the new incarnation's #1 (DACLE would
    acknowledge the step, and the mission end, before that record reached it)."""
    bus = MemoryBus()
    barrier = StepBarrier(bus.board("dacle"), "dacle", upstream=["aiip"])
    barrier.processed(MEASURES, 50, 7)
    _declare(bus, step=60, seq=1, incarnation=8)
    assert not barrier.wait(60, timeout=0.0)
    barrier.processed(MEASURES, 1, 8)
    assert barrier.wait(60, timeout=0.0)


def test_a_malformed_progress_record_is_ignored() -> None:
    bus = MemoryBus()
    barrier = StepBarrier(bus.board("dacle"), "dacle", upstream=["aiip"])
    _declare(bus, step=2, seq=1, incarnation=7)
    barrier.processed(MEASURES, 1, 7)
    bus.board("aiip").write(progress_key("aiip"), {"step": 9, "t": 9.0, "outputs": {MEASURES: 1}})
    bus.board("aiip").write(progress_key("aiip"), ["not", "progress"])
    assert barrier.upstream_step() == 2  # the last well-formed one stands
    assert barrier.wait(2, timeout=0.0)
