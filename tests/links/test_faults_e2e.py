"""Fault profiles end to end (small scenario, free-running at 4x): the
launcher applies the fault at its time, the mission goes on to its end, and no control record
is lost (summary.json ``messages.control.lost``). Slow: each is a whole launch."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

SMALL = Path(__file__).parents[1] / "deploy" / "data" / "small.toml"


def _scenario_without_distractor(tmp_path: Path) -> Path:
    """The small scenario without its UV engine. With it, a free-running run's fire-sensor
    footprints (80 m range) can join the engine's grid region and the fire's into one; once the
    cameras discarded that region's alarm, the fire in it raises none (docs/dacle.md, "Known
    limitation"; these fault tests are not about it)."""
    import tomli_w

    from comets_core.config import tomllib

    doc = tomllib.loads(SMALL.read_text())
    doc.pop("distractors")
    path = tmp_path / "small_no_distractor.toml"
    path.write_text(tomli_w.dumps(doc))
    return path


def _launch(tmp_path: Path, profile: str) -> dict:
    mission = tmp_path / "m.toml"
    scenario = _scenario_without_distractor(tmp_path)
    mission.write_text(
        '[mission]\nname = "small"\n'
        f"scenario = {json.dumps(str(scenario))}\nobserve_time = 20.0\nmax_time = 400.0\n"
        '[[aiip]]\nuav = "marvin"\ncam = "photo"\non_board = true\n'
    )
    out = tmp_path / "out"
    r = subprocess.run(
        [sys.executable, "-m", "deploy", "launch", str(mission), "--realtime", "--speed", "4"]
        + ["--faults", profile, "--no-report", "--quiet", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    if r.returncode != 0:  # the links' state says whether a link held the records back
        summary = out / "summary.json"
        links = json.loads(summary.read_text()).get("links") if summary.exists() else None
        pytest.fail(f"{r.stderr[-2000:]}\nlinks: {json.dumps(links)[:4000]}")
    return json.loads((out / "summary.json").read_text())


@pytest.mark.slow
@pytest.mark.parametrize("profile", ["kill-dacle", "kill-aiip", "kill-router", "partition"])
def test_fault_profile_loses_no_control_record(tmp_path: Path, profile: str) -> None:
    s = _launch(tmp_path, profile)
    assert s["end"] in ("observation done", "patrol done", "time limit")
    applied = [f["what"] for f in s["faults"]]
    assert applied and all(f["ok"] for f in s["faults"]), s["faults"]
    if profile.startswith("kill"):
        assert any(w.startswith("restart") for w in applied)
    else:
        assert any(w.startswith("heal") for w in applied)
    control = s["messages"]["control"]
    assert control["expected"] > 0 and control["lost"] == 0, control["consumers"]
    assert min(a["error_m"] for a in s["alarms"]) < 3.0  # the fire was found


@pytest.mark.slow
@pytest.mark.parametrize("profile", ["degraded-wifi", "blackouts"])
def test_link_profile_with_outages_loses_no_control_record(tmp_path: Path, profile: str) -> None:
    s = _launch(tmp_path, profile)
    assert s["end"] in ("observation done", "patrol done", "time limit")
    assert all(v["profile"] == profile for v in s["links"].values())
    # the links did drop out (random outages, mean up 40-60 s, over a mission of minutes)
    assert sum(v["outages"] for v in s["links"].values()) > 0, s["links"]
    control = s["messages"]["control"]
    assert control["expected"] > 0 and control["lost"] == 0, control["consumers"]
    assert min(a["error_m"] for a in s["alarms"]) < 3.0  # the fire was found


@pytest.mark.slow
def test_radio_modem_link_is_shaped(tmp_path: Path) -> None:
    s = _launch(tmp_path, "radio-modem-64k")
    links = s["links"]
    assert set(links) == {"marvin", "heliv", "karma"}
    assert all(v["profile"] == "radio-modem-64k" for v in links.values())
    assert links["heliv"]["params"]["rate_bps"] == 4 * 64_000  # scaled with --speed 4
    # the link carried what it could: never more than its rate over the run
    assert links["heliv"]["up"]["bytes"] * 8 <= 1.3 * 4 * 64_000 * s["wall_time_s"]
    assert s["end"] in ("observation done", "patrol done", "time limit")
    # (measured: DACLE misses the last few of Marvin's records that reached the router as the
    # mission ends over this link, 4-7 of ~330; docs/deploy.md, open problems)
    assert s["messages"]["control"]["expected"] > 0
