"""``comets dacle``: the offline story and the TOML configuration."""

from __future__ import annotations

import math

import pytest

from deploy.cli import main


def test_story_command_prints_the_paper_outcome(capsys) -> None:
    assert main(["dacle", "--story"]) == 0
    out = capsys.readouterr().out
    assert out.count("detected") == 3
    assert "confirmed alarm 2" in out and out.count("discarded alarm") == 2


def test_story_figure(tmp_path) -> None:
    png = tmp_path / "fig17.png"
    assert main(["dacle", "--story", "--figure", str(png)]) == 0
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"


def test_toml_configuration(tmp_path) -> None:
    from deploy.commands.dacle import _load_config

    f = tmp_path / "dacle.toml"
    f.write_text(
        "reorder_window = 0.5\nknown_uavs = ['heliv']\n"
        "[sensor]\npd0 = 0.8\n[tracker]\nlook_min_angle_deg = 20.0\ngate = 11.34\n"
    )
    cfg = _load_config(str(f), None)
    assert cfg.reorder_window == 0.5 and cfg.known_uavs == ("heliv",)
    assert cfg.sensor.pd0 == 0.8
    assert cfg.tracker.look_min_angle == pytest.approx(math.radians(20.0))
    assert cfg.tracker.gate == 11.34
    cfg2 = _load_config(str(f), ["marvin"])
    assert cfg2.known_uavs == ("marvin",)


def test_bad_configuration_is_reported(tmp_path, capsys) -> None:
    f = tmp_path / "bad.toml"
    f.write_text("[tracker]\ndiscard = 0.95\n")
    assert main(["dacle", "--story", "--config", str(f)]) == 2
    assert "bad configuration" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("body", "needle"),
    [
        ("[dacle]\nreorder_windw = 0.5\n", "dacle: unknown key 'reorder_windw'"),
        ("[dacle.trackr]\ngate = 9.0\n", "dacle: unknown table [dacle.trackr]"),
        ("[tracker]\nconfrm = 0.9\n", "tracker: unknown key 'confrm'"),
        ("[sensor]\npd0 = 'high'\n", "sensor.pd0: Input should be a valid number"),
        ("[dacle]\ngrid_shape = [0, 10]\n", "dacle.grid_shape[0]"),
        ("reorder_window = [\n", "not valid TOML"),
    ],
)
def test_unknown_or_bad_keys_exit_2_naming_file_table_and_key(tmp_path, capsys, body, needle):
    f = tmp_path / "dacle.toml"
    f.write_text(body)
    assert main(["dacle", "--story", "--config", str(f)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(f) in err and needle in err, err
