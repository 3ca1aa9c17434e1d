"""``comets soak``: one long launched mission, sampling every node's memory and queues.

The mission file is copied with ``observe_time`` and ``max_time`` out of reach, so the mission
runs (at ``speed`` × real time) until the soak stops it (SIGINT: the launcher stops the nodes in
order and writes its summary). Every ``every`` seconds it samples, for each process of the
launch (the router, every node, the launcher itself), the resident memory (``VmRSS`` from
``/proc``), and from the blackboard each node's counters (``slots``: per-key state held,
``watch_overflow``: records its watch queues dropped, received counts, rejections). Samples go
to ``OUT/soak.jsonl``; ``OUT/soak.json`` gives per process the RSS after the warm-up, at the end,
the peak, and the growth in percent; and how much of it is shared memory (``RssShmem``: the
pages of other processes' Zenoh shared-memory pools it reads frames from, bounded by their
size), with the growth of the rest (``private_growth_pct``). Times count from the moment every
node answers.

The warm-up is the mission's start-up, not a share of the run. A mission changes its workload
at each stage: during the search only Marvin's fire sensor works for DACLE; for confirmation
and observation Heliv's and Karma's cameras stream, and the AIIPs and DACLE get new keys and new
work (at 4× on Lousã, 14-17 minutes in). Memory that grows then is the new stage's working set,
not a leak, and the search alone is steady for long enough to look settled. So by default
(:func:`warmup_end`) the warm-up lasts until the mission observes (its last stage, which a soak
never leaves) and no node's ``slots`` (the keys it holds state for) has changed for ``settle``
seconds since; it ends at that last change, and the soak measures ``minutes`` more.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the concrete board: its session and ledger
    from blackboard import Blackboard


def _status_kib(pid: int, field: str) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith(field):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def rss_kib(pid: int) -> int | None:
    """The process's resident memory (``VmRSS``), KiB."""
    return _status_kib(pid, "VmRSS:")


def shmem_kib(pid: int) -> int | None:
    """The shared memory part of its RSS (``RssShmem``), KiB: on one host Zenoh hands payloads
    of a few KiB and more (frames) over shared memory, and a receiver maps each sender's pool
    (16 MiB), whose pages count in its RSS as the pool's allocator first touches them."""
    return _status_kib(pid, "RssShmem:")


def launch_processes(launcher_pid: int) -> dict[str, int]:
    """``name → pid`` of the launcher and its children (router, nodes)."""
    out = {"launcher": launcher_pid}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            if ppid != launcher_pid:
                continue
            argv = [a.decode() for a in (entry / "cmdline").read_bytes().split(b"\0") if a]
        except (OSError, ValueError, IndexError):
            continue
        if "node" in argv:
            out[argv[argv.index("node") + 1]] = int(entry.name)
        elif "router" in argv:
            out["router"] = int(entry.name)
    return out


def board_counters(bb: Blackboard, timeout: float = 2.0) -> dict[str, dict[str, Any]]:
    """Each live node's blackboard counters (its ``@bb/stats`` queryable)."""
    import msgpack
    import zenoh

    out = {}
    for reply in bb.session.get(
        f"{bb.prefix}@bb/stats/*",
        target=zenoh.QueryTarget.ALL,
        consolidation=zenoh.ConsolidationMode.NONE,
        timeout=timeout,
    ):
        if reply.ok is None:
            continue
        try:
            st = msgpack.unpackb(reply.ok.payload.to_bytes(), raw=False)
        except Exception:  # noqa: BLE001 - a garbled answer is skipped, not fatal
            continue
        keep = ("slots", "watch_overflow", "rejected_total", "gaps", "missed")
        out[st["node"]] = {k: st.get(k) for k in keep}
        out[st["node"]]["received"] = sum((st.get("received") or {}).values())
    return out


def growth(samples: list[dict[str, Any]], warmup_s: float) -> dict[str, dict[str, float]]:
    """Per process: RSS (MiB) after the warm-up (samples with ``t`` ≥ ``warmup_s``), at the end,
    the peak, growth in percent."""
    out: dict[str, dict[str, float]] = {}
    names = {n for s in samples for n in s["rss_kib"]}
    for n in sorted(names):
        after = [s for s in samples if s["rss_kib"].get(n) and s["t"] >= warmup_s]
        if len(after) < 2:
            continue
        rss = [s["rss_kib"][n] for s in after]
        first, last = rss[0], rss[-1]
        out[n] = {
            "rss_after_warmup_mib": round(first / 1024, 1),
            "rss_end_mib": round(last / 1024, 1),
            "rss_peak_mib": round(max(rss) / 1024, 1),
            "growth_pct": round(100.0 * (last - first) / first, 2),
        }
        shm = [(s.get("shmem_kib") or {}).get(n) for s in (after[0], after[-1])]
        if None not in shm:  # what of the growth is other processes' shared memory pools
            out[n]["shmem_after_warmup_mib"] = round(shm[0] / 1024, 1)
            out[n]["shmem_end_mib"] = round(shm[1] / 1024, 1)
            private = (first - shm[0], last - shm[1])
            out[n]["private_growth_pct"] = round(100.0 * (private[1] - private[0]) / private[0], 2)
    return out


def mission_stage(bb: Blackboard, timeout: float = 2.0) -> str:
    """The mission's stage from the vehicles' tasks (as the launcher's monitor tells it):
    ``observation`` once any vehicle observes, else ``confirmation``, ``search`` or ``idle``."""
    kinds = set()
    for rec in bb.query("uav/*/task", timeout=timeout):
        if isinstance(rec.value, dict):
            kinds.add(rec.value.get("kind"))
    for stage, kind in (("observation", "observe"), ("confirmation", "goto_view")):
        if kind in kinds:
            return stage
    return "search" if kinds - {"idle", None} else "idle"


def warmup_end(
    samples: list[dict[str, Any]], settle: float, stage: str = "observation"
) -> float | None:
    """When the warm-up ended: the time of the last change of any node's ``slots`` (the
    number of keys it holds state for) since the mission reached ``stage`` (each sample's
    ``"stage"``; samples without one count as in it), once ``settle`` s have passed since
    without one; None until then. A node that did not answer one sample is not a change.

    >>> slots = lambda t: {"dacle": {"slots": 11 if t < 30 else 21}}
    >>> s = [{"t": t, "boards": slots(t)} for t in range(0, 200, 10)]
    >>> warmup_end(s, settle=120.0)
    30
    >>> warmup_end(s[:10], settle=120.0) is None
    True
    """
    first = next((i for i, s in enumerate(samples) if s.get("stage", stage) == stage), None)
    if first is None:
        return None
    known: dict[str, Any] = {}
    last_change = samples[first]["t"]
    for i, sample in enumerate(samples):
        for node, board in sample["boards"].items():
            slots = board.get("slots")
            if i > first and known.get(node, "new") != slots:
                last_change = sample["t"]
            known[node] = slots
    return last_change if samples[-1]["t"] - last_change >= settle else None


def soak_mission_file(mission_file: Path, out: Path) -> Path:
    """A copy of ``mission_file`` whose mission never ends by itself (every other table, e.g.
    ``[links.<uav>]`` and ``[[faults]]``, kept as it is)."""
    import tomli_w  # the TOML writer of tomli's author: nested tables and arrays of tables

    from comets_core.config import tomllib

    doc = tomllib.loads(Path(mission_file).read_text())
    m = doc["mission"]
    m["observe_time"] = 1.0e7
    m["max_time"] = 1.0e7
    if str(m["scenario"]).endswith(".toml") and not Path(m["scenario"]).is_absolute():
        m["scenario"] = str((Path(mission_file).parent / m["scenario"]).resolve())
    path = out / "soak_mission.toml"
    path.write_text(tomli_w.dumps(doc))
    return path


def run_soak(
    mission_file: Path,
    out: Path,
    *,
    minutes: float,
    every: float = 10.0,
    speed: float = 4.0,
    warmup: float | None = None,
    settle: float = 120.0,
    max_warmup: float = 2400.0,
    startup_timeout: float = 300.0,
    say: Callable[[str], None] | None = print,
) -> dict[str, Any]:
    """Run the soak (module docstring) and return what ``soak.json`` holds.

    Times count from the moment every node answers on the blackboard. The warm-up is
    ``warmup`` s if given, else it ends as :func:`warmup_end` says (``settle``), or at
    ``max_warmup`` s if the slots never settle (``warmup_settled`` false). The soak then
    measures ``minutes`` more.
    """
    from blackboard import Blackboard
    from blackboard.config import free_port

    out.mkdir(parents=True, exist_ok=True)
    path = soak_mission_file(mission_file, out)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    mission = f"soak{os.getpid()}"
    cmd = [sys.executable, "-m", "deploy", "launch", str(path), "--out", str(out / "run")]
    cmd += ["--listen", endpoint, "--mission", mission, "--no-report", "--quiet"]
    cmd += ["--speed", repr(float(speed))]
    duration = 60.0 * minutes
    warmup_s: float | None = warmup  # known once the warm-up is over
    settled = warmup is not None
    samples: list[dict[str, Any]] = []
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    t0 = time.monotonic()
    started: float | None = None  # when every node answered: the soak's clock starts there
    bb = None
    interrupted = False  # Ctrl-C / SIGINT: stop, and still say what was measured
    try:
        with open(out / "soak.jsonl", "w") as log:
            while proc.poll() is None:
                now = time.monotonic()
                if started is None and now - t0 > startup_timeout:
                    break
                if warmup_s is not None and started is not None:
                    if now - started >= warmup_s + duration:
                        break
                time.sleep(every)
                if bb is None:
                    try:
                        bb = Blackboard.open(
                            mission, "soak", mode="client", connect=(endpoint,), announce=False
                        )
                    except Exception:  # noqa: BLE001 - the router may not be up yet
                        bb = None
                procs = launch_processes(proc.pid)
                boards = board_counters(bb) if bb is not None else {}
                nodes = set(procs) - {"launcher", "router"}
                if started is None:
                    if not (nodes and nodes <= set(boards)):
                        continue  # still starting: not sampled
                    started = time.monotonic()
                sample = {
                    "t": round(time.monotonic() - started, 1),
                    "stage": mission_stage(bb) if bb is not None else None,
                    "rss_kib": {n: rss_kib(p) for n, p in procs.items()},
                    "shmem_kib": {n: shmem_kib(p) for n, p in procs.items()},
                    "boards": boards,
                }
                samples.append(sample)
                log.write(json.dumps(sample) + "\n")
                log.flush()
                if warmup_s is None:
                    warmup_s = warmup_end(samples, settle)
                    settled = warmup_s is not None
                    if warmup_s is None and sample["t"] >= max_warmup:
                        warmup_s = sample["t"]
                    if warmup_s is not None and say:
                        say(f"soak: warm-up over at t={warmup_s:.0f} s; measuring {minutes:g} min")
                if say:
                    total = sum(v or 0 for v in sample["rss_kib"].values()) / 1024
                    say(f"soak t={sample['t']:.0f} s: {len(procs)} processes, {total:.0f} MiB")
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if bb is not None:
            bb.close()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=120)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    measured = samples[-1]["t"] - warmup_s if samples and warmup_s is not None else 0.0
    result = {
        "minutes": minutes,
        "every_s": every,
        "speed": speed,
        "warmup_s": warmup_s,
        "warmup_settled": settled,
        "measured_s": round(measured, 1),
        "samples": len(samples),
        "launch_exit": proc.returncode,
        "startup_s": None if started is None else round(started - t0, 1),
        "ended_early": measured < duration - every,
        "interrupted": interrupted,
        "processes": growth(samples, warmup_s) if warmup_s is not None else {},
        "boards_last": samples[-1]["boards"] if samples else {},
    }
    (out / "soak.json").write_text(json.dumps(result, indent=2) + "\n")
    return result
