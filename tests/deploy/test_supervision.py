"""Supervision: restart policies, the lockstep stall watch, the watchdog's
summary, and ``kill -9`` of DACLE, an AIIP and the router during ``comets launch``."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from deploy.stall import StallWatch, describe_stall
from deploy.supervise import POLICIES, Supervisor, policy_for
from deploy.watchdog import write_fallback
from tests.deploy.test_launch_e2e import (
    SEED,
    embedded_summary,
    mission_processes,
    processes_under,
    small_mission,
)

SLEEPER = [sys.executable, "-c", "import time; time.sleep(60)"]


def test_launched_processes_get_few_malloc_arenas_unless_told_otherwise(tmp_path, monkeypatch):
    from deploy.supervise import MALLOC_ARENAS, spawn

    show = [sys.executable, "-c", "import os; print(os.environ['MALLOC_ARENA_MAX'])"]
    monkeypatch.delenv("MALLOC_ARENA_MAX", raising=False)
    child = spawn("a", show, log_path=tmp_path / "a.log")
    child.proc.wait(timeout=60)
    assert (tmp_path / "a.log").read_text().splitlines()[-1] == MALLOC_ARENAS
    monkeypatch.setenv("MALLOC_ARENA_MAX", "8")  # the user's own setting wins
    child = spawn("b", show, log_path=tmp_path / "b.log")
    child.proc.wait(timeout=60)
    assert (tmp_path / "b.log").read_text().splitlines()[-1] == "8"


def test_policies_per_node_kind():
    assert policy_for("dacle").restart and policy_for("aiip-heliv-ir").restart
    assert policy_for("router").restart and policy_for("control").restart
    assert not policy_for("sim-heliv").restart
    assert not policy_for("something-else").restart
    assert all(p.why for p in POLICIES.values())


def test_supervisor_restarts_until_the_policy_gives_up(tmp_path):
    sup = Supervisor()
    sup.add("dacle", SLEEPER, log_path=tmp_path / "dacle.log")
    sup.add("sim-karma", SLEEPER, log_path=tmp_path / "sim.log")
    try:
        assert sup.check()
        for n in range(POLICIES["dacle"].max_restarts):
            sup.items["dacle"].child.proc.kill()
            sup.items["dacle"].child.proc.wait()
            assert sup.check(), n
            assert sup.items["dacle"].child.alive()
        assert sup.summary()["restarts"] == {"dacle": 3}
        sup.items["dacle"].child.proc.kill()
        sup.items["dacle"].child.proc.wait()
        assert not sup.check()  # a fourth death: gone for good
        assert sup.events[-1]["event"] == "exited for good"
    finally:
        sup.stop(grace=1.0)


def test_a_vehicle_is_not_restarted(tmp_path):
    sup = Supervisor()
    sup.add("sim-karma", SLEEPER, log_path=tmp_path / "sim.log")
    try:
        sup.items["sim-karma"].child.proc.send_signal(signal.SIGKILL)
        sup.items["sim-karma"].child.proc.wait()
        assert not sup.check()
        assert "rewind" in sup.events[-1]["why"]
    finally:
        sup.stop(grace=1.0)


def test_a_fault_takes_a_child_out_while_the_loop_checks_them(tmp_path):
    """FaultActions kills and restarts from the injector's thread while the launcher's loop
    checks the children: a Lousã kill-dacle run died of "dictionary changed size during
    iteration". A child taken out is not seen dead, hence not restarted by the loop."""
    import threading

    from deploy.faults import FaultActions
    from deploy.plan import NodeSpec

    sup = Supervisor()
    for name in ("dacle", "aiip-heliv-ir", "control", "sim-karma"):
        sup.add(name, SLEEPER, log_path=tmp_path / f"{name}.log")
    actions = FaultActions(sup, [NodeSpec("dacle", "ground")])
    errors: list[BaseException] = []
    done = threading.Event()

    def loop() -> None:
        try:
            while not done.is_set():
                sup.check()
                sup.restarting(1.0)
                sup.children  # noqa: B018 - the property iterates them
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    checker = threading.Thread(target=loop)
    checker.start()
    try:
        for _ in range(3):
            actions.kill("dacle")  # SIGKILL: seen dead by a check that still held it
            time.sleep(0.05)
            assert "dacle" not in sup.items
            actions.restart("dacle")
        for _ in range(3000):  # the bare take / put back, as fast as they go
            sup.put_back(sup.take("control"))
    finally:
        done.set()
        checker.join(timeout=30)
        sup.stop(grace=1.0)
    assert not errors, errors
    assert sup.summary()["restarts"] == {"dacle": 3}  # the faults' restarts, none of check's
    assert [e["event"] for e in sup.events].count("restarted") == 0


class FakeBoard:
    def __init__(self):
        self.cbs = []

    def watch(self, keyexpr, cb):
        self.cbs.append(cb)


class Rec:
    def __init__(self, key, value):
        self.key, self.value = key, value


def test_the_stall_watch_names_the_node_and_the_records_it_waits_for():
    now = [0.0]
    bb = FakeBoard()
    watch = StallWatch(bb, timeout=10.0, clock=lambda: now[0])
    progress = {
        "sim-heliv": {"step": 5, "t": 5.0, "outputs": {"uav/heliv/firesensor": [6, 11]}},
        "aiip-heliv-ir": {"step": 5, "t": 5.0, "outputs": {"aiip/heliv/ir/measures": [4, 12]}},
        "dacle": {"step": 4, "t": 4.0, "outputs": {}},
        "control": {"step": 4, "t": 4.0, "outputs": {}},
    }
    for node, p in progress.items():
        bb.cbs[0](Rec(f"progress/{node}", p))
    now[0] = 9.0
    assert watch.check() is None
    now[0] = 11.0
    reason = watch.check()
    assert reason.startswith("stalled: dacle has not completed step 5")
    assert "aiip/heliv/ir/measures#4 (aiip-heliv-ir)" in reason
    assert "uav/heliv/firesensor#6 (sim-heliv)" in reason
    watch.pause(30.0)
    assert watch.check() is None
    bb.cbs[0](Rec("progress/dacle", {"step": 5, "t": 5.0}))
    now[0] = 12.0
    assert watch.check() is None
    assert "no node completed a step" in describe_stall({}, 10.0)


def test_the_watchdog_writes_a_summary_from_the_last_checkpoint(tmp_path):
    (tmp_path / "summary.partial.json").write_text(
        json.dumps({"end": "running", "sim_time_s": 42.0, "alarms": [{"id": 1}]})
    )
    assert write_fallback(tmp_path, time.time() - 1, 12345) is not None
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["alarms"] == [{"id": 1}]
    assert "died before the end" in s["end"] and "42.0" in s["end"]
    # a summary the launcher wrote itself is left alone
    assert write_fallback(tmp_path, 0.0, 12345) is None


# ----------------------------------------------------------------------------- end to end


def launch_with(tmp_path: Path, mission: str, victim: str, action, *extra: str):
    """Launch the small mission; once ``victim``'s log says it runs, wait 4 s and ``action``
    its pid; return (exit code, summary, output)."""
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "deploy", "launch", str(small_mission(tmp_path)), "--quiet"]
    cmd += ["--out", str(out), "--no-report", "--mission", mission, "--seed", str(SEED), *extra]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    log = out / "logs" / ("dacle.log" if victim == "router" else f"{victim}.log")
    deadline = time.monotonic() + 180
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if log.exists() and ": running" in log.read_text():
                break
            time.sleep(0.2)
        time.sleep(4.0)
        pid = victim_pid(out, mission, victim)
        action(pid)
        output, _ = proc.communicate(timeout=400)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, json.loads((out / "summary.json").read_text()), output


def victim_pid(out: Path, mission: str, victim: str) -> int:
    if victim == "router":
        first = (out / "logs" / "router.log").read_text().splitlines()[0]
        endpoint = first.split("--listen ")[1].split()[0]
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            argv = [a.decode() for a in (entry / "cmdline").read_bytes().split(b"\0")]
        except OSError:
            continue
        if victim == "router":
            if "router" in argv and endpoint in argv:
                return int(entry.name)
        elif "node" in argv and victim in argv and mission in argv:
            return int(entry.name)
    raise AssertionError(f"no process for {victim}")


def recorded_readings(out: Path) -> dict[str, int]:
    """Distinct firesensor readings and AIIP measures records in the recording."""
    from deploy.recording import read_recording

    seen: dict[str, set] = {"reading": set(), "measures": set()}
    for key, env in read_recording(out / "recording.mcap"):
        kind = "reading" if key.endswith("/firesensor") else "measures"
        if key.endswith("/firesensor") or key.endswith("/measures"):
            seen[kind].add((key, env.writer, env.incarnation, env.seq))
    return {k: len(v) for k, v in seen.items()}


def assert_fault_free(summary, embedded):
    assert summary["end"] == "observation done", summary["end"]
    assert [a["status"] for a in summary["alarms"]] == [a["status"] for a in embedded["alarms"]]
    for la, ea in zip(summary["alarms"], embedded["alarms"], strict=True):
        if ea["status"] == "confirmed":
            d = max(abs(x - y) for x, y in zip(la["position"], ea["position"], strict=True))
            assert d <= 1.0, (la, ea)


@pytest.mark.slow
@pytest.mark.parametrize("victim", ["dacle", "aiip-heliv-visual", "router"])
def test_kill_9_during_launch_is_restarted_with_the_fault_free_outcome(tmp_path, victim):
    embedded = embedded_summary(tmp_path / "embedded")
    mission = f"v{os.getpid()}x{time.time_ns() % 10**9}"
    code, summary, output = launch_with(
        tmp_path, mission, victim, lambda pid: os.kill(pid, signal.SIGKILL)
    )
    assert code == 0, output
    sup = summary["supervision"]
    assert sup["restarts"] == {victim: 1}, sup
    assert [e["event"] for e in sup["events"]] == ["exited", "restarted"]
    assert_fault_free(summary, embedded)
    counts = sup["dacle_counts"]
    recorded = recorded_readings(tmp_path / "run")
    # every reading fused exactly once (a redelivered one is dropped as a duplicate)
    why = (counts, recorded)
    assert counts["accepted:reading"] == recorded["reading"], why
    assert counts["accepted:measures"] == recorded["measures"], why

    assert mission_processes(mission) == []


@pytest.mark.slow
def test_a_stalled_lockstep_ends_the_mission_with_a_reason(tmp_path):
    """DACLE frozen (SIGSTOP): alive but silent. The launch ends, naming it."""
    mission = f"st{os.getpid()}x{time.time_ns() % 10**9}"
    code, summary, output = launch_with(
        tmp_path, mission, "dacle", lambda pid: os.kill(pid, signal.SIGSTOP), "--stall-timeout", "8"
    )
    assert code == 1, output
    assert summary["end"].startswith("stalled: dacle has not completed step"), summary["end"]
    assert "records of that step" in summary["end"]
    assert mission_processes(mission) == []


@pytest.mark.slow
def test_killing_the_launcher_still_leaves_a_summary(tmp_path):
    mission = f"kl{os.getpid()}x{time.time_ns() % 10**9}"
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "deploy", "launch", str(small_mission(tmp_path)), "--quiet"]
    cmd += ["--out", str(out), "--no-report", "--mission", mission, "--seed", str(SEED)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and not (out / "summary.partial.json").exists():
        time.sleep(0.2)
    proc.kill()
    proc.wait()
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not (out / "summary.json").exists():
        time.sleep(0.2)
    summary = json.loads((out / "summary.json").read_text())
    assert "launcher" in summary["end"] and "died before the end" in summary["end"]
    assert "alarms" in summary
    deadline = time.monotonic() + 30
    while (mission_processes(mission) or processes_under(out)) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert mission_processes(mission) == []
    assert processes_under(out) == []  # the router (its config is in OUT) ended too


def test_a_launch_refuses_to_mix_runs(tmp_path):
    """Old DACLE state in OUT would be fused with a new run starting at t = 0."""
    out = tmp_path / "run"
    (out / "dacle_state").mkdir(parents=True)
    (out / "dacle_state" / "journal.1.log").write_bytes(b"old")
    cmd = [sys.executable, "-m", "deploy", "launch", str(small_mission(tmp_path)), "--quiet"]
    res = subprocess.run([*cmd, "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "dacle_state" in lines[0] and "earlier run" in lines[0]
    assert not (out / "logs").exists()  # nothing was started
