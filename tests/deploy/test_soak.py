"""``comets soak`` for 2 minutes on the small mission (slow): every process sampled throughout,
none died, and the growth report is written (the 30-minute command is documented in
docs/deploy.md, "Soak")."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tests.deploy.test_launch_e2e import NODES, small_mission


@pytest.mark.slow
def test_two_minute_soak(tmp_path):
    out = tmp_path / "soak"
    cmd = [sys.executable, "-m", "deploy", "soak", str(small_mission(tmp_path)), "--json"]
    cmd += ["--minutes", "1.4", "--every", "5", "--speed", "4", "--warmup", "36", "--out", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    result = json.loads(res.stdout)
    assert result == json.loads((out / "soak.json").read_text())
    assert not result["ended_early"]
    assert result["samples"] >= 15
    assert result["warmup_s"] == 36 and result["measured_s"] >= 84 - 5
    procs = result["processes"]
    assert set(procs) == NODES | {"router", "launcher"}, sorted(procs)
    for name, g in procs.items():
        assert g["rss_after_warmup_mib"] > 50, (name, g)  # sampled once running, not at start
        if name != "launcher":  # its monitor keeps frames for the report by design
            # a leak of a few MB per minute shows; measured here: router 0.0 %, nodes 0-10 %
            assert g["growth_pct"] < 30.0, (name, g)
    boards = result["boards_last"]
    assert {"dacle", "control", "heliv", "sim-heliv"} <= set(boards)
    for b in boards.values():
        assert b["slots"] >= 0 and b["watch_overflow"] >= 0
    lines = (out / "soak.jsonl").read_text().splitlines()
    assert len(lines) == result["samples"]
    assert json.loads((out / "run" / "summary.json").read_text())["end"] == "interrupted"


def test_the_soak_copy_never_ends_and_keeps_every_table(tmp_path):
    from comets_core.config import tomllib
    from deploy.mission_file import load_mission_file
    from deploy.soak import soak_mission_file

    src = tmp_path / "m.toml"
    src.write_text(
        '[mission]\nname = "m"\nscenario = "lousa"\nobserve_time = 30.0\n'
        "[links.marvin]\nrate_bps = 64000\ndelay_s = 0.2\n"
        '[[faults]]\nkill = "dacle"\nt = 10.0\nrestart_after = 5.0\n'
    )
    out = soak_mission_file(src, tmp_path)
    doc, before = tomllib.loads(out.read_text()), tomllib.loads(src.read_text())
    assert doc["mission"]["observe_time"] == doc["mission"]["max_time"] == 1.0e7
    assert doc["links"] == before["links"] and doc["faults"] == before["faults"]
    load_mission_file(out)  # still a valid mission file


def test_the_warmup_ends_at_the_last_change_of_the_keys_held() -> None:
    from deploy.soak import warmup_end

    def sample(t, **slots):
        return {"t": t, "boards": {n: {"slots": v} for n, v in slots.items()}}

    patrol = [sample(t, dacle=11, ir=4) for t in range(0, 100, 10)]
    observe = [sample(t, dacle=21, ir=7) for t in range(100, 300, 10)]
    assert warmup_end(patrol, settle=120) is None  # not yet 120 s without a change
    assert warmup_end(patrol + observe[:12], settle=120) is None  # t = 210
    assert warmup_end(patrol + observe[:13], settle=120) == 100  # t = 220
    # the search alone is steady for long: the warm-up waits for the observation
    search = [{**sample(t, dacle=11, ir=4), "stage": "search"} for t in range(0, 600, 10)]
    watch = [{**sample(t, dacle=21, ir=7), "stage": "observation"} for t in range(600, 800, 10)]
    assert warmup_end(search, settle=120) is None
    assert warmup_end(search + watch[:12], settle=120) is None
    assert warmup_end(search + watch, settle=120) == 600
    # a node that missed one sample is not a change; a new count is
    gap = [
        *patrol,
        sample(100, dacle=11),
        *(sample(t, dacle=11, ir=4) for t in range(110, 250, 10)),
    ]
    assert warmup_end(gap, settle=120) == 0
    assert warmup_end([*gap, sample(250, dacle=12, ir=4)], settle=120) is None


def test_growth_tells_shared_memory_from_the_rest() -> None:
    from deploy.soak import growth

    def sample(t, rss, shm):
        return {"t": t, "rss_kib": {"launcher": rss}, "shmem_kib": {"launcher": shm}}

    # 100 MiB private + a frame sender's pool being touched: 10 -> 26 MiB of shared pages
    samples = [
        sample(0, 110 * 1024, 10 * 1024),
        sample(5, 200, 1),
        sample(10, 127 * 1024, 26 * 1024),
    ]
    g = growth(samples, warmup_s=5)["launcher"]
    assert g["growth_pct"] == round(100 * (127 * 1024 - 200) / 200, 2)  # from the first after
    g = growth([samples[0], samples[2]], warmup_s=0)["launcher"]
    assert (g["rss_after_warmup_mib"], g["rss_end_mib"], g["growth_pct"]) == (110.0, 127.0, 15.45)
    assert (g["shmem_after_warmup_mib"], g["shmem_end_mib"]) == (10.0, 26.0)
    assert g["private_growth_pct"] == 1.0
    # samples of an older soak.jsonl, without shared memory
    g = growth([{"t": 0, "rss_kib": {"a": 100}}, {"t": 1, "rss_kib": {"a": 110}}], 0)["a"]
    assert g["growth_pct"] == 10.0 and "private_growth_pct" not in g


@pytest.mark.slow
def test_an_interrupted_soak_still_says_what_it_measured(tmp_path):
    import signal
    import time

    out = tmp_path / "soak"
    cmd = [sys.executable, "-m", "deploy", "soak", str(small_mission(tmp_path))]
    cmd += ["--minutes", "30", "--every", "2", "--warmup", "4", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 240
    jsonl = out / "soak.jsonl"
    while time.monotonic() < deadline and proc.poll() is None:
        if jsonl.exists() and len(jsonl.read_text().splitlines()) >= 5:
            break
        time.sleep(1)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=180)
    assert proc.returncode == 130, err[-3000:]
    assert "interrupted" in err.splitlines()[-1]
    result = json.loads((out / "soak.json").read_text())
    assert result["interrupted"] and result["ended_early"] and result["samples"] >= 5
    assert result["processes"]["launcher"]["rss_end_mib"] > 50
    assert json.loads((out / "run" / "summary.json").read_text())["end"] == "interrupted"
