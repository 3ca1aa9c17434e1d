"""Link profiles and faults in the mission file: parsing, the named
profiles, refusals naming the field (exit 2), and the injector's timing."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from deploy.faults import FaultInjector
from deploy.links import PROFILES, KillFault, PartitionFault, fault_profile
from deploy.mission_file import MissionFileError, load_mission_file

SMALL = Path(__file__).parents[1] / "deploy" / "data" / "small.toml"


def mission(tmp_path: Path, extra: str = "") -> Path:
    path = tmp_path / "m.toml"
    path.write_text(
        f'[mission]\nname = "t"\nscenario = {json.dumps(str(SMALL))}\nmax_time = 100.0\n' + extra
    )
    return path


def test_profiles_and_explicit_fields(tmp_path: Path) -> None:
    mf = load_mission_file(
        mission(
            tmp_path,
            '[links.heliv]\nprofile = "radio-modem-64k"\ndelay_s = 0.3\n'
            "[links.marvin]\nrate_bps = 2e6\noutages = [[10.0, 20.0]]\n"
            '[[faults]]\nkill = "dacle"\nt = 30.0\nrestart_after = 5.0\n'
            '[[faults]]\npartition = ["marvin", "heliv"]\nt = 40.0\nuntil = 60.0\n',
        )
    )
    heliv = mf.links["heliv"]
    assert heliv.rate_bps == 64e3 and heliv.delay_s == 0.3  # the profile, overridden
    assert mf.links["marvin"].outages == [(10.0, 20.0)]
    assert isinstance(mf.faults[0], KillFault) and mf.faults[0].restart_after == 5.0
    assert isinstance(mf.faults[1], PartitionFault) and mf.faults[1].until == 60.0
    # speed scaling: rates x speed, delays / speed
    p = heliv.params(8.0)
    assert p.rate_bps == 512e3 and p.delay_s == pytest.approx(0.3 / 8)
    assert set(PROFILES) == {"wifi", "degraded-wifi", "radio-modem-64k", "blackouts"}


@pytest.mark.parametrize(
    ("extra", "field"),
    [
        ('[links.heliv]\nprofile = "carrier-pigeon"\n', "links.heliv.profile"),
        ("[links.heliv]\nrate_bps = -64000.0\n", "links.heliv.rate_bps"),
        ("[links.heliv]\nbandwidth = 3\n", "links.heliv.bandwidth"),
        ('[[faults]]\nkill = "dacle"\nt = -1.0\n', "faults #1.t"),
        ('[[faults]]\npartition = ["heliv"]\nt = 30.0\nuntil = 20.0\n', "faults #1"),
    ],
)
def test_bad_link_or_fault_names_the_field(tmp_path: Path, extra: str, field: str) -> None:
    with pytest.raises(MissionFileError, match=field.replace(".", r"\.")):
        load_mission_file(mission(tmp_path, extra))


@pytest.mark.parametrize(
    ("extra", "args", "says"),
    [
        ('[links.heliv]\nprofile = "carrier-pigeon"\n', [], "links.heliv.profile"),
        ("[links.heliv]\nrate_bps = -5\n", [], "links.heliv.rate_bps"),
        ('[[faults]]\nkill = "dacle"\nt = 500.0\n', ["--realtime"], "faults #1.t"),
        ('[[faults]]\nkill = "nobody"\nt = 5.0\n', ["--realtime"], "faults #1.kill"),
        ("", ["--faults", "tornado"], "--faults"),
        ("", ["--faults", "kill-dacle"], "--realtime"),
    ],
)
def test_launch_refuses_bad_input_with_one_line(
    tmp_path: Path, extra: str, args: list[str], says: str
) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "deploy", "launch", str(mission(tmp_path, extra)), *args],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and says in lines[0], lines


def test_fault_profile_expands_partition_to_every_uav() -> None:
    links, faults = fault_profile("partition", ["marvin", "heliv"])
    assert links == {} and faults[0].partition == ["marvin", "heliv"]
    links, faults = fault_profile("radio-modem-64k", ["heliv"])
    assert links["heliv"].rate_bps == 64e3 and links["heliv"].profile == "radio-modem-64k"


def test_injector_applies_faults_at_their_mission_times() -> None:
    t = [0.0]
    calls: list[tuple[str, float]] = []
    faults = [
        KillFault(kill="dacle", t=2.0, restart_after=3.0),
        PartitionFault(partition=["heliv"], t=1.0, until=4.0),
    ]
    inj = FaultInjector({}, faults, ["marvin", "heliv"], speed=4.0)
    assert inj.needs_proxies == ["heliv"]
    inj.open_links(("127.0.0.1", 9))
    inj.plan(
        kill=lambda n: calls.append((f"kill {n}", t[0])),
        restart=lambda n: calls.append((f"restart {n}", t[0])),
        router_down=lambda: None,
        router_up=lambda: None,
    )
    inj.start(lambda: t[0])
    import time

    t[0] = 1.0
    time.sleep(0.2)
    assert inj.proxies["heliv"].is_down  # partitioned from t = 1 for 3 mission s (0.75 s)
    t[0] = 2.0  # the mission time may stall now: the ends are timed on the wall clock
    time.sleep(1.2)
    assert not inj.proxies["heliv"].is_down
    inj.close()
    assert [c for c, _ in calls] == ["kill dacle", "restart dacle"]
    applied = inj.summary()["faults"]
    assert [a["what"] for a in applied] == [
        "partition heliv",
        "kill -9 dacle",
        "heal heliv",
        "restart dacle",
    ]
    starts = [a for a in applied if not a["what"].startswith(("heal", "restart"))]
    assert all(a["t"] >= a["planned_t"] for a in starts)
    # the ends come their duration / speed of wall time after the starts: 3 s at 4x
    wall = {a["what"]: a["wall_s"] for a in applied}
    assert wall["heal heliv"] - wall["partition heliv"] >= 0.7
    assert wall["restart dacle"] - wall["kill -9 dacle"] >= 0.7
