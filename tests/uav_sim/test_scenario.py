from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.uav_sim.conftest import make_doc
from uav_sim.scenario import ScenarioError, builtin_scenarios, load_scenario, parse_scenario
from uav_sim.terrain import build_terrain, scenario_dem


def test_lousa_mirrors_paper_section_5():
    s = load_scenario("lousa")
    assert "lousa" in builtin_scenarios()
    assert s.area.size == (310.0, 400.0)
    assert (s.area.origin_e, s.area.origin_n, s.area.utm_zone) == (564627.0, 4443961.0, 29)
    assert np.allclose(s.fires[0].position, [0.0, 0.0])  # Table II's GPS point
    uv = [d for d in s.distractors if "uv" in d.sensors]
    assert len(uv) == 2 and {d.kind for d in uv} == {"engine", "glint"}
    assert any("ir" in d.sensors and d.kind in ("rock", "roof") for d in s.distractors)
    assert any("visual" in d.sensors and d.kind == "object" for d in s.distractors)
    assert any(c.kind == "concrete" for c in s.cover)
    assert {v.type for v in s.vehicles} == {"marvin", "heliv", "karma"}
    assert s.sweep_first and s.search_spacing == 30.0


def test_lousa_terrain_puts_fire_at_200_m_and_dem_has_utm():
    s = load_scenario("lousa")
    tr = build_terrain(s)
    assert tr.heights.sample(np.array([0.0]), np.array([0.0]))[0] == pytest.approx(200.0, abs=1e-3)
    dem = scenario_dem(s, tr)
    assert dem.utm_origin == (564627.0, 4443961.0) and dem.utm_zone == "29N"
    assert dem.height(0.0, 0.0) == pytest.approx(200.0, abs=1e-3)
    # The apron is levelled: small height spread inside it.
    apron = next(c for c in s.cover if c.name == "apron")
    centre = apron.polygon.mean(axis=0)
    e, n = np.meshgrid(centre[0] + np.arange(-15, 16, 3.0), centre[1] + np.arange(-15, 16, 3.0))
    assert np.ptp(dem.height(e, n)) < 0.5


def test_generated_relief_is_seeded(small_scenario):
    a = build_terrain(small_scenario)
    b = build_terrain(small_scenario)
    assert np.array_equal(a.heights.data, b.heights.data)
    assert np.array_equal(a.texture.data, b.texture.data)
    other = parse_scenario(make_doc(scenario={"name": "x", "seed": 12}))
    assert not np.array_equal(build_terrain(other).heights.data, a.heights.data)
    assert np.std(a.heights.data) > 0.5


def test_scenario_file_round_trip(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(
        """
[scenario]
name = "t"
[area]
utm_zone = 30
origin_e = 1.0
origin_n = 2.0
e_min = -10.0
e_max = 10.0
n_min = -5.0
n_max = 5.0
[[fires]]
position = [1.0, 2.0]
radius = 1.0
intensity = 10.0
"""
    )
    s = load_scenario(p)
    assert s.area.utm_zone == 30 and s.fires[0].flame_height == 0.0 and s.source == str(p)


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"area": {"utm_zone": 99}}, "area.utm_zone"),
        ({"fires": [{"position": [0, 0], "radius": -1.0, "intensity": 1.0}]}, "fires[0].radius"),
        ({"fires": [{"position": [0], "radius": 1.0, "intensity": 1.0}]}, "fires[0].position"),
        ({"cover": [{"kind": "lava", "polygon": [[0, 0], [1, 0], [0, 1]]}]}, "cover[0].kind"),
        ({"cover": [{"kind": "trees", "polygon": [[0, 0], [1, 0]]}]}, "cover[0].polygon"),
        (
            {"distractors": [{"kind": "glint", "sensors": ["uv"], "position": [0, 0]}]},
            "distractors[0].intensity",
        ),
        (
            {"distractors": [{"kind": "rock", "sensors": ["radar"], "position": [0, 0]}]},
            "distractors[0].sensors",
        ),
        ({"vehicles": [{"type": "zeppelin", "start": [0, 0, 1]}]}, "vehicles[0].type"),
        ({"sun": {"elevation_deg": -5.0}}, "sun.elevation_deg"),
        ({"search": {"sweep_first": "yes"}}, "search.sweep_first"),
    ],
)
def test_bad_fields_are_named(change, needle):
    doc = make_doc(**change)
    if "area" in change:
        doc["area"] = {**make_doc()["area"], **change["area"]}
    with pytest.raises(ScenarioError, match=needle.replace("[", r"\[").replace("]", r"\]")):
        parse_scenario(doc)


def test_unknown_builtin_and_bad_toml(tmp_path):
    with pytest.raises(ScenarioError, match="no scenario"):
        load_scenario("atlantis")
    p = tmp_path / "bad.toml"
    p.write_text("[area\n")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(p)


LOUSA_TOML = Path(__file__).resolve().parents[2] / "uav_sim" / "scenarios" / "lousa.toml"


@pytest.mark.parametrize(
    ("old", "new", "needle"),
    [
        ("[[fires]]", "[[fire]]", "unknown table [fire]"),
        ("flame_height =", "flame_heigth =", "fires[0]: unknown key 'flame_heigth'"),
        ("[search]", "[serach]", "unknown table [serach]"),
        ("sweep_first = true", "sweep_first = 1", "search.sweep_first"),
    ],
)
def test_misspelled_table_or_key_exits_2_naming_file_and_key(tmp_path, capsys, old, new, needle):
    """A ``[[fire]]`` typo used to run a mission with no fire and exit 0."""
    from deploy.cli import main

    text = LOUSA_TOML.read_text()
    assert old in text
    bad = tmp_path / "typo.toml"
    bad.write_text(text.replace(old, new, 1))
    code = main(["mission", "--scenario", str(bad), "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and str(bad) in err and needle in err, err
    assert not (tmp_path / "o" / "summary.json").exists()
