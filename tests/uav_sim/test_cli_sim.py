from __future__ import annotations

from deploy.cli import main


def test_sim_list_and_bad_scenario(capsys):
    assert main(["sim", "--list"]) == 0
    assert "lousa" in capsys.readouterr().out
    assert main(["sim", "--sweep", "--scenario", "atlantis"]) == 2
    assert "no scenario" in capsys.readouterr().err
