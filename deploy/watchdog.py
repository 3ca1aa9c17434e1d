"""``python -m deploy.watchdog PID OUT``: leaves a ``summary.json`` if the launcher dies.

``comets launch`` starts this tiny process (standard library only, its own session, not tied
to the launcher's life) next to the mission. It polls the launcher's pid. If the launcher (and
with it its monitor, recorder and report) is gone without having written ``OUT/summary.json``,
the watchdog writes one from the launcher's last checkpoint (``OUT/summary.partial.json``,
refreshed every few seconds) with ``end`` saying what happened, then exits. The nodes end by
themselves (their parent-death signal).
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

PARTIAL = "summary.partial.json"


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` runs (a zombie, dead but not yet reaped, counts as gone)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


def write_fallback(out: Path, started: float, pid: int) -> Path | None:
    """``summary.json`` from the checkpoint unless the launcher wrote one after ``started``."""
    final = out / "summary.json"
    if final.exists() and final.stat().st_mtime >= started:
        return None
    try:
        summary = json.loads((out / PARTIAL).read_text())
    except (OSError, ValueError):
        summary = {}
    at = summary.get("sim_time_s")
    summary["end"] = (
        f"launcher (pid {pid}) died before the end: its monitor, recorder and report were lost"
        + (f"; last checkpoint at mission time {at:.1f} s" if isinstance(at, (int, float)) else "")
    )
    summary.setdefault("supervision", {})["launcher_died_at"] = time.time()
    tmp = out / "summary.json.tmp"
    tmp.write_text(json.dumps(summary, indent=2) + "\n")
    os.replace(tmp, final)
    return final


def watch(pid: int, out: Path, poll: float = 0.5) -> int:
    started = time.time()
    while pid_alive(pid):
        time.sleep(poll)
    written = write_fallback(out, started, pid)
    if written is not None:
        print(f"watchdog: launcher {pid} died; wrote {written}", file=sys.stderr)
    return 0


if __name__ == "__main__":  # pragma: no cover - exercised by the launcher tests
    sys.exit(watch(int(sys.argv[1]), Path(sys.argv[2])))
