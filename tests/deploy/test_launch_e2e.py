"""``comets launch`` end to end on the small scenario: every node its own process gives the
embedded mission's outcome for the same seed; Ctrl-C leaves no process behind."""

from __future__ import annotations

import copy
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parents[2]
SMALL = REPO / "tests" / "deploy" / "data" / "small.toml"
SEED = 3
NODES = {
    "sim-marvin",
    "sim-heliv",
    "sim-karma",
    "aiip-heliv-ir",
    "aiip-heliv-visual",
    "aiip-marvin-photo",
    "dacle",
    "control",
}


def small_mission(tmp_path: Path) -> Path:
    path = tmp_path / "small_mission.toml"
    path.write_text(
        "[mission]\n"
        'name = "small"\n'
        f"scenario = {json.dumps(str(SMALL))}\n"
        "[[aiip]]\n"
        'uav = "marvin"\n'
        'cam = "photo"\n'
        "on_board = true\n"
    )
    return path


_EMBEDDED: dict[int, dict[str, Any]] = {}


def embedded_summary(out: Path, seed: int = SEED) -> dict[str, Any]:
    """The in-process mission's summary on the small scenario (seeded, so run once per seed)."""
    from deploy.mission import Mission, MissionOptions

    if seed not in _EMBEDDED:
        opts = MissionOptions(scenario=str(SMALL), seed=seed, out=out, report=False, progress=None)
        _EMBEDDED[seed] = Mission(opts).run()
    return copy.deepcopy(_EMBEDDED[seed])


def _command_lines() -> list[tuple[int, list[bytes]]]:
    """``(pid, argv)`` of every live process but this one."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            out.append((int(entry.name), (entry / "cmdline").read_bytes().split(b"\0")))
        except OSError:
            continue
    return out


def mission_processes(mission: str) -> list[int]:
    """Pids of live processes whose command line names ``mission``."""
    name = mission.encode()
    return [pid for pid, argv in _command_lines() if name in argv and b"node" in argv]


def processes_under(path: Path) -> list[int]:
    """Pids of live processes with an argument inside ``path`` (e.g. a run's router config)."""
    prefix = str(path).encode()
    return [pid for pid, argv in _command_lines() if any(a.startswith(prefix) for a in argv)]


def run_launch(mission_file: Path, out: Path, *extra: str, mission: str) -> dict[str, Any]:
    cmd = [sys.executable, "-m", "deploy", "launch", str(mission_file), "--seed", str(SEED)]
    cmd += ["--out", str(out), "--no-report", "--quiet", "--mission", mission, *extra]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=400)
    assert res.returncode == 0, res.stdout + res.stderr
    said = next(line for line in res.stdout.splitlines() if line.startswith("outputs in"))
    assert "summary.json" in said and "report.html" not in said  # --no-report writes none
    return json.loads((out / "summary.json").read_text())


def assert_same_outcome(launched: dict[str, Any], embedded: dict[str, Any]) -> None:
    """Same alarms and statuses, positions within 0.2 m (docs/deploy.md)."""
    assert launched["end"] == embedded["end"] == "observation done"
    # a lockstep run loses no record, behind the router's rate limits too: one frame dropped
    # on the way changes the outcome, and so can a pose (the control centre follows the search
    # path pose by pose); a vehicle's poses of a step pass the limit as one burst
    lost = {c: launched["messages"][c]["consumers"] for c in ("control", "telemetry", "bulk")}
    lost = {c: m for c, m in lost.items() if any(v["lost"] for v in m.values())}
    assert not lost, lost
    ids = [a["id"] for a in embedded["alarms"]]
    assert [a["id"] for a in launched["alarms"]] == ids
    for la, ea in zip(launched["alarms"], embedded["alarms"], strict=True):
        assert la["status"] == ea["status"], (la, ea)
        diff = max(abs(x - y) for x, y in zip(la["position"], ea["position"], strict=True))
        assert diff <= 0.2, (la, ea)
    assert any(a["status"] == "confirmed" for a in embedded["alarms"])
    for ch in ("control", "telemetry", "bulk"):
        assert launched["messages"][ch]["sent"] > 0
        assert launched["messages"][ch]["received"] > 0
    # every AIIP reports its frames, processed and dropped by reason, in both modes
    assert set(launched["frames"]) == set(embedded["frames"]) == {n for n in NODES if "aiip" in n}
    for name, counts in launched["frames"].items():
        assert counts["processed"] > 0 and counts["failed"] == 0, (name, counts)


def assert_clean_run(out: Path, mission: str) -> None:
    logs = {p.stem for p in (out / "logs").glob("*.log")}
    assert logs == NODES | {"router"}  # the router runs in its own process, with its own log
    assert "Traceback" not in (out / "logs" / "router.log").read_text()
    for name in NODES:
        text = (out / "logs" / f"{name}.log").read_text()
        assert f"{name}: stopped" in text, text[-2000:]
        assert "Traceback" not in text, text[-2000:]
    assert (out / "recording.mcap").stat().st_size > 0
    assert (out / "dacle_state").is_dir()
    assert mission_processes(mission) == []


@pytest.mark.slow
def test_launch_equals_embedded_mission(tmp_path):
    embedded = embedded_summary(tmp_path / "embedded")
    mission = f"t{os.getpid()}x{time.time_ns() % 10**9}"
    launched = run_launch(small_mission(tmp_path), tmp_path / "launch", mission=mission)
    assert_same_outcome(launched, embedded)
    assert launched["hosts"] == "local"
    assert_clean_run(tmp_path / "launch", mission)


def start_and_wait_for_nodes(tmp_path: Path, mission: str) -> tuple[subprocess.Popen, Path]:
    """A launch of the small mission, returned once every node process is running."""
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "deploy", "launch", str(small_mission(tmp_path)), "--quiet"]
    cmd += ["--out", str(out), "--no-report", "--mission", mission]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 120
    logs = out / "logs"
    while time.monotonic() < deadline:
        up = [p for p in logs.glob("*.log") if ": running" in p.read_text()]
        if len(up) == len(NODES):
            break
        if proc.poll() is not None:
            pytest.fail(proc.stdout.read().decode())
        time.sleep(0.2)
    else:
        proc.kill()
        pytest.fail("the nodes did not start within 120 s")
    assert len(mission_processes(mission)) == len(NODES)
    return proc, out


def test_ctrl_c_stops_every_node(tmp_path):
    mission = f"c{os.getpid()}x{time.time_ns() % 10**9}"
    proc, out = start_and_wait_for_nodes(tmp_path, mission)
    try:
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=60) == 130
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert mission_processes(mission) == []
    summary = json.loads((out / "summary.json").read_text())
    assert summary["end"] == "interrupted"
    for name in NODES:
        assert f"{name}: stopped" in (out / "logs" / f"{name}.log").read_text()


def test_nodes_end_with_a_killed_launcher(tmp_path):
    mission = f"k{os.getpid()}x{time.time_ns() % 10**9}"
    proc, _ = start_and_wait_for_nodes(tmp_path, mission)
    proc.kill()  # no chance to clean up: the nodes' parent-death signal must do it
    proc.wait()
    deadline = time.monotonic() + 30

    def left_behind() -> list[int]:  # the nodes, and the router (its config is in the run's out)
        return sorted(set(mission_processes(mission)) | set(processes_under(tmp_path)))

    while left_behind() and time.monotonic() < deadline:
        time.sleep(0.2)
    left = left_behind()
    what = {pid: argv for pid, argv in _command_lines() if pid in left}
    for pid in left:  # do not leave them behind for the rest of the suite
        os.kill(pid, signal.SIGKILL)
    assert left == [], what


def test_a_node_that_dies_ends_the_mission(tmp_path):
    mission = f"d{os.getpid()}x{time.time_ns() % 10**9}"
    proc, out = start_and_wait_for_nodes(tmp_path, mission)
    try:
        victim = next(
            pid
            for pid in mission_processes(mission)
            # a vehicle is not restarted (deploy/supervise.py POLICIES): the mission ends
            if b"sim-karma" in Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        )
        os.kill(victim, signal.SIGKILL)
        assert proc.wait(timeout=90) == 1
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert mission_processes(mission) == []
    assert json.loads((out / "summary.json").read_text())["end"] == "a node stopped"


@pytest.mark.slow
def test_roles_as_separate_hosts_equal_embedded_mission(tmp_path):
    """The multi-host deployment (compose.yaml) on loopback: one `--role` process per host."""
    from blackboard.config import free_port

    embedded = embedded_summary(tmp_path / "embedded")
    path = small_mission(tmp_path)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    mission = f"r{os.getpid()}x{time.time_ns() % 10**9}"
    common = ["--mission", mission, "--seed", str(SEED), "--out", str(tmp_path / "roles")]
    base = [sys.executable, "-m", "deploy", "launch", str(path)]
    router = subprocess.Popen(
        [*base, "--role", "router", "--listen", endpoint, "--no-report", "--quiet", *common],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    roles = ("ground", "marvin", "heliv", "karma")
    logs = {role: tmp_path / f"{role}.log" for role in roles}
    hosts = []
    for role in roles:
        with open(logs[role], "wb") as log:
            cmd = [*base, "--role", role, "--connect", endpoint, *common]
            hosts.append(subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT))
    try:
        assert router.wait(timeout=300) == 0, router.stdout.read().decode()
        for role, h in zip(roles, hosts, strict=True):
            assert h.wait(timeout=60) == 0, logs[role].read_text()[-3000:]
    finally:
        for p in (router, *hosts):
            if p.poll() is None:
                p.kill()
                p.wait()
    launched = json.loads((tmp_path / "roles" / "summary.json").read_text())
    assert launched["hosts"] == "remote"
    assert_same_outcome(launched, embedded)
    assert mission_processes(mission) == []
