"""DurableCore: a :class:`~dacle.core.DacleCore` whose every input survives ``kill -9``.

Write-ahead: an input is journaled before it is processed; its outputs are handed to the caller
(the node publishes them) and :meth:`DurableCore.published` then journals a marker. After a
crash, :meth:`DurableCore.open` restores the snapshot, replays the journal through the core and
returns as pending outputs the events that had not been marked published, plus the current
state of every alarm and the grid (slot writes, idempotent). Measures are thus fused exactly
once; an event is published at least once (exactly once unless the kill fell between its
publication and its marker).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from comets_core import keys
from comets_core.dem import DEM
from dacle.core import DacleConfig, DacleCore, Inbound, Outbound
from dacle.journal import Journal


class DurableCore:
    """Journal-backed DACLE core (module docstring)."""

    def __init__(
        self,
        core: DacleCore,
        journal: Journal | None,
        published: int,
        snapshot_every: int = 500,
    ) -> None:
        self.core = core
        self.journal = journal
        self.published_events = published
        self.snapshot_every = snapshot_every
        self._since_snapshot = 0

    @classmethod
    def open(
        cls,
        state_dir: str | Path | None,
        config: DacleConfig | None = None,
        dem: DEM | None = None,
        *,
        snapshot_every: int = 500,
        fsync: bool = True,
    ) -> tuple[DurableCore, list[Outbound]]:
        """Recover (or start) the state in ``state_dir``; returns the outputs still to publish.

        ``state_dir=None`` gives a volatile core (no journal). ``config`` and ``dem`` are used
        when there is no snapshot yet; a recovered core keeps the configuration it ran with.
        """
        if state_dir is None:
            return cls(DacleCore(config, dem), None, 0, snapshot_every), []
        journal = Journal(state_dir, fsync=fsync)
        core, published, entries = journal.recover()
        if core is None:
            core = DacleCore(config, dem)
        events: list[Outbound] = []
        n_replayed = 0
        # the markers follow the inputs whose events they cover: read them all first
        published = max([published] + [e[1] for e in entries if e[0] == "pub"])
        for entry in entries:
            kind = entry[0]
            before = core.n_events
            if kind == "in":
                outs = core.process(entry[1], entry[2])
            elif kind == "drain":
                outs = core.drain()
            elif kind == "flush":
                outs = core.flush()
            else:  # "pub" markers
                continue
            n_replayed += 1
            evs = [o for o in outs if o.key == keys.DACLE_EVENTS]
            events += evs[max(published - before, 0) :]
        self = cls(core, journal, published, snapshot_every)
        self._since_snapshot = n_replayed
        pending = events + core.alarm_outputs() + core.grid_output(force=True)
        core.tracker.changed.clear()
        return self, pending

    # ------------------------------------------------------------------ inputs

    def handle(self, rec: Inbound, now: float | None = None) -> list[Outbound]:
        """Journal then process one record (a duplicate is dropped before the journal)."""
        if rec.seq >= 0 and rec.id in self.core.seen:
            self.core.count("duplicate")
            return []
        if self.journal is not None:
            self.journal.append(("in", rec, now))
        self._since_snapshot += 1
        return self.core.process(rec, now)

    def drain(self) -> list[Outbound]:
        """Release the reorder window (journaled, since it changes the processing order)."""
        if not self.core._heap:
            return []
        if self.journal is not None:
            self.journal.append(("drain",))
        return self.core.drain()

    def flush(self) -> list[Outbound]:
        if self.journal is not None:
            self.journal.append(("flush",))
        return self.core.flush()

    def published(self) -> None:
        """Mark every event emitted so far as published; snapshot now and then."""
        if self.core.n_events != self.published_events:
            self.published_events = self.core.n_events
            if self.journal is not None:
                self.journal.append(("pub", self.published_events))
        if self.journal is not None and self._since_snapshot >= self.snapshot_every:
            self.snapshot()

    def snapshot(self) -> None:
        if self.journal is not None:
            self.journal.snapshot(self.core, self.published_events)
            self._since_snapshot = 0

    def close(self) -> None:
        if self.journal is not None:
            self.journal.close()

    def stats(self) -> dict[str, Any]:
        return self.core.stats() | {"published_events": self.published_events}
