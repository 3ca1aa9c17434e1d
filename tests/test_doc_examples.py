"""The docs' code examples run: every module's ``Examples`` section (doctest) and every script
under ``examples/`` (as zenoh-python runs its examples), so an example cannot rot unseen."""

from __future__ import annotations

import doctest
import importlib
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("blackboard", "aiip", "dacle", "uav_sim", "comets_core", "deploy", "benchmarks")
#: Arguments that keep an example short in the suite (its docstring shows the full run).
EXAMPLE_ARGS = {"fire_sensor_sweep.py": ["--until", "30"]}


def _modules_with_examples() -> list[str]:
    out = []
    for package in PACKAGES:
        for path in sorted((REPO / package).rglob("*.py")):
            if ">>> " in path.read_text(encoding="utf-8"):
                rel = path.relative_to(REPO).with_suffix("")
                parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
                out.append(".".join(parts))
    return out


MODULES = _modules_with_examples()


def test_there_are_examples_to_run() -> None:
    assert len(MODULES) >= 5 and list((REPO / "examples").glob("*.py"))


@pytest.mark.parametrize("name", MODULES)
def test_module_examples(name: str) -> None:
    module = importlib.import_module(name)
    flags = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE
    result = doctest.testmod(module, optionflags=flags, verbose=False, report=True)
    assert result.attempted > 0, f"{name}: no example found"
    assert result.failed == 0, f"{name}: {result.failed} of {result.attempted} examples failed"


@pytest.mark.parametrize("script", sorted(p.name for p in (REPO / "examples").glob("*.py")))
def test_example_script_runs(script: str) -> None:
    argv = [sys.executable, str(REPO / "examples" / script), *EXAMPLE_ARGS.get(script, [])]
    proc = subprocess.run(argv, cwd=REPO, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.strip(), "an example prints what it shows"
