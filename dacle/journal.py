"""Crash-safe persistence of DACLE's state: an append-only journal plus periodic snapshots.

Every input record is journaled (and, by default, fsync'ed) *before* it is processed, and a
``published`` marker after its outputs went out. A restart loads the latest snapshot
(:mod:`dacle.snapshot`: versioned msgpack of plain fields, not a pickle), replays the journal
written since, and so resumes exactly where the killed process was: a measure journaled before
the kill is fused once (its id ``(key, writer, incarnation, seq)`` is in the restored ``seen``
set, so the blackboard delivering it again is a duplicate), and one that never reached the
journal was never acknowledged.

Layout of the state directory::

    snapshot.msgpack     the snapshot document of dacle.snapshot (format_version 3)
    journal.<n>.log      frames: 4-byte length, 4-byte CRC32, msgpack of an entry
                         (dacle.snapshot.encode of ("in", Inbound, now), ("drain",),
                         ("flush",) or ("pub", n))

A torn last frame (a kill in the middle of a write) fails its length or CRC check and is
dropped together with anything after it. A state directory of format version 1
(``snapshot.pkl`` and pickled frames) is still read, through the restricted unpickler of
:func:`dacle.snapshot.load_legacy_pickle`, and the next snapshot replaces it.
"""

from __future__ import annotations

import logging
import os
import struct
import zlib
from pathlib import Path
from typing import Any

from dacle import snapshot as snap

log = logging.getLogger(__name__)

_HEADER = struct.Struct(">II")
SNAPSHOT = "snapshot.msgpack"
LEGACY_SNAPSHOT = "snapshot.pkl"  # format version 1


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError as exc:  # some filesystems cannot open a directory: the rename still holds
        log.debug("cannot fsync directory %s: %s", path, exc)
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class Journal:
    """The journal and snapshots of one state directory (module docstring)."""

    def __init__(self, state_dir: str | Path, *, fsync: bool = True) -> None:
        self.dir = Path(state_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.fsync = fsync
        self.segment = 0
        self._fh: Any = None

    # ------------------------------------------------------------------ reading

    def _segments(self) -> list[int]:
        out = []
        for p in self.dir.glob("journal.*.log"):
            try:
                out.append(int(p.name.split(".")[1]))
            except (IndexError, ValueError):
                continue
        return sorted(out)

    def _path(self, segment: int) -> Path:
        return self.dir / f"journal.{segment}.log"

    @staticmethod
    def _read_frames(path: Path) -> tuple[list[Any], int]:
        """Entries of a journal file and the byte length of its valid prefix."""
        data = path.read_bytes()
        entries, pos = [], 0
        while pos + _HEADER.size <= len(data):
            length, crc = _HEADER.unpack_from(data, pos)
            start, end = pos + _HEADER.size, pos + _HEADER.size + length
            if end > len(data) or zlib.crc32(data[start:end]) != crc:
                break
            payload = data[start:end]
            try:
                if snap.is_legacy_pickle(payload):
                    entries.append(snap.load_legacy_pickle(payload))
                else:
                    entries.append(snap.decode(snap.loads(payload)))
            except (snap.SnapshotError, ValueError, TypeError) as exc:
                # a frame with a valid CRC that does not decode: stop at the valid prefix
                log.warning("%s: journal frame at byte %d unreadable (%s)", path, pos, exc)
                break
            pos = end
        return entries, pos

    def recover(self) -> tuple[Any | None, int, list[Any]]:
        """``(core or None, events published, journal entries after the snapshot)``.

        Truncates a torn tail so new frames append after the last valid one.
        """
        core, published, first = None, 0, 0
        current, legacy = self.dir / SNAPSHOT, self.dir / LEGACY_SNAPSHOT
        if current.exists():
            core, first, published = snap.restore_core(snap.loads(current.read_bytes()))
        elif legacy.exists():
            state = snap.load_legacy_pickle(legacy.read_bytes())
            if not isinstance(state, dict) or not {"core", "segment", "published"} <= set(state):
                raise snap.SnapshotError(f"{legacy}: not a version-1 DACLE snapshot")
            core, published, first = state["core"], state["published"], state["segment"]
            core = snap.complete_legacy_core(core)
            log.info(
                "%s: version-1 snapshot read; the next is version %d", legacy, snap.FORMAT_VERSION
            )
        entries: list[Any] = []
        segs = [s for s in self._segments() if s >= first]
        for s in segs:
            got, valid = self._read_frames(self._path(s))
            entries += got
            if valid != self._path(s).stat().st_size:
                with open(self._path(s), "r+b") as fh:
                    fh.truncate(valid)
        self.segment = max(segs) if segs else first
        return core, published, entries

    # ------------------------------------------------------------------ writing

    def _open(self) -> Any:
        if self._fh is None:
            self._fh = open(self._path(self.segment), "ab")
        return self._fh

    def append(self, entry: Any) -> None:
        """Append one entry durably (flush + fsync unless disabled)."""
        payload = snap.dumps(snap.encode(entry))
        fh = self._open()
        fh.write(_HEADER.pack(len(payload), zlib.crc32(payload)) + payload)
        fh.flush()
        if self.fsync:
            os.fsync(fh.fileno())

    def snapshot(self, core: Any, published: int) -> None:
        """Write a snapshot of ``core`` and start a new journal segment; old ones are removed.

        Order matters for a kill at any point: the new (empty) segment exists before the
        snapshot names it, and old segments go only after the snapshot is in place.
        """
        new = self.segment + 1
        self._path(new).touch()
        data = snap.dumps(snap.snapshot_document(core, segment=new, published=published))
        tmp = self.dir / f"{SNAPSHOT}.tmp"
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, self.dir / SNAPSHOT)
        (self.dir / LEGACY_SNAPSHOT).unlink(missing_ok=True)
        _fsync_dir(self.dir)
        if self._fh is not None:
            self._fh.close()
            self._fh = None
        old, self.segment = self.segment, new
        for s in self._segments():
            if s <= old:
                self._path(s).unlink(missing_ok=True)

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None
