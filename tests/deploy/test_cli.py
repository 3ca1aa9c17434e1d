"""The ``comets`` command finds its subcommands and the bench harness formats rows."""

from __future__ import annotations

import json

import pytest

from benchmarks.harness import Row, format_table, rows_to_json, time_per_call
from deploy.cli import build_parser, main


def test_help_lists_bench() -> None:
    parser = build_parser()
    assert "bench" in parser.format_help()


def test_no_command_prints_help_and_fails(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 2
    assert "usage: comets" in capsys.readouterr().out


def test_unknown_bench_group_is_a_clear_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "nosuchgroup"]) == 2
    assert "unknown benchmark group 'nosuchgroup'" in capsys.readouterr().err


def test_row_ratio_and_output() -> None:
    row = Row.compare("x ms", 2.0, "ms", "y", 4.0)
    assert row.ratio == 0.5
    table = format_table([row])
    assert "x ms" in table and "0.500" in table
    assert json.loads(rows_to_json([row]))[0]["baseline_value"] == 4.0


def test_time_per_call_is_positive() -> None:
    assert time_per_call(lambda: sum(range(100)), min_time=0.01, repeat=3) > 0
